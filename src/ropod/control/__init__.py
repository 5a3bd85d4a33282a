"""The compliant controller: laws, safety layer, allocation, and the composed CompliantController."""

from .config import ControllerConfig
from .controller import CompliantController
from .faults import FAULT_REASONS, Fault
from .gravity import SlopeCompensation
from .records import LAWS, Law
from .standstill import StandstillAid

__all__ = ["FAULT_REASONS", "LAWS", "CompliantController", "ControllerConfig", "Fault", "Law", "SlopeCompensation",
           "StandstillAid"]
