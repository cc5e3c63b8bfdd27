"""Measurements on equilibria: elastic moduli of the paper's Figs. 2-4
(:mod:`.moduli`) and calibration of the microscopic parameters from tissue
data (:mod:`.calibrate`)."""

from .calibrate import Calibration, CalibrationError, calibrate
from .moduli import (
    FIT_MAX_LOAD,
    PARAMETERS,
    bending_modulus,
    continuation,
    cubic_profile,
    effective_thickness,
    equilibrium_sensitivity,
    linear_fit,
    load_steps,
    shear_modulus,
    uniaxial_moduli,
)

__all__ = [
    "FIT_MAX_LOAD",
    "PARAMETERS",
    "Calibration",
    "CalibrationError",
    "bending_modulus",
    "calibrate",
    "continuation",
    "cubic_profile",
    "effective_thickness",
    "equilibrium_sensitivity",
    "linear_fit",
    "load_steps",
    "shear_modulus",
    "uniaxial_moduli",
]
