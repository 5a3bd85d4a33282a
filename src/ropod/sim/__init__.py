"""Closed-loop simulation: plant + sensors + controller + a person pushing."""
