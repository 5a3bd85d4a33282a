"""Simulated robots and their sensors (never imports a controller)."""
