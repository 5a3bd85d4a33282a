"""Compliant control laws and the composed controller."""
