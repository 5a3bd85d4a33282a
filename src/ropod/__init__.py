"""ropod: force-sensorless compliant control for holonomic mobile robots.

A disturbance observer estimates a person's push from wheel encoders and the
commanded force; an impedance law makes the base feel lighter and less sticky.
Specification: J.J.E. Unkel, "ROPOD: Force Sensorless Compliant Control for
Mobile Robots" (master's thesis, TU Eindhoven).
"""

__version__ = "0.1.0"
