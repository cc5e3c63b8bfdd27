"""Measurements on equilibria, split by job.

* :mod:`.sensitivity`: exact derivatives of equilibria with respect to the
  stiffnesses, ``dx/dk = -K^-1 d(grad Pi)/dk``, and the linear response
  ``K^-1 f`` (the linear algebra the moduli's derivatives and calibration use);
* :mod:`.moduli`: the measurement protocols of the paper's Figs. 2-4
  (uniaxial tension, in-plane shear, plate bending), their load
  continuation and fits (secant moduli, eqs ``uniax``, ``extforce``,
  ``flex``), and the tangent moduli from one linear solve per load case;
* :mod:`.calibrate`: microscopic parameters ``k1``, ``k2``, ``k3`` from
  measured tissue properties, with their seed-to-seed uncertainty.
"""

from .calibrate import Calibration, CalibrationError, CalibrationWarning, calibrate
from .moduli import (
    FIT_MAX_LOAD,
    affine_strain,
    bending_modulus,
    continuation,
    cubic_profile,
    effective_thickness,
    linear_fit,
    load_steps,
    shear_modulus,
    tangent_shear_modulus,
    tangent_uniaxial_moduli,
    uniaxial_moduli,
)
from .sensitivity import PARAMETERS, equilibrium_sensitivity, linear_response, sensitivity_series

__all__ = [
    "FIT_MAX_LOAD",
    "PARAMETERS",
    "Calibration",
    "CalibrationError",
    "CalibrationWarning",
    "affine_strain",
    "bending_modulus",
    "calibrate",
    "continuation",
    "cubic_profile",
    "effective_thickness",
    "equilibrium_sensitivity",
    "linear_fit",
    "linear_response",
    "load_steps",
    "sensitivity_series",
    "shear_modulus",
    "tangent_shear_modulus",
    "tangent_uniaxial_moduli",
    "uniaxial_moduli",
]
