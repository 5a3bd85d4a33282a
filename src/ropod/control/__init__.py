"""The compliant controller: laws, safety layer, allocation, and the composed CompliantController."""

from .config import ControllerConfig
from .constraint import FixedAxle
from .controller import CompliantController
from .faults import FAULT_REASONS, Fault
from .gravity import SlopeCompensation
from .mass_check import MassCheck
from .records import LAWS, Law
from .standstill import StandstillAid

__all__ = ["FAULT_REASONS", "LAWS", "CompliantController", "ControllerConfig", "Fault", "FixedAxle", "Law",
           "MassCheck", "SlopeCompensation", "StandstillAid"]
