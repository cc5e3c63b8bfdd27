"""equitissue: cell-resolved mechanics of embryonic tissue (Czirok & Isai).

Cells are particles with a position and an orientation, joined by elastic
beams that bend, twist and stretch. Mechanical equilibrium is found by
Newton's method on the sparse stiffness matrix; the paper's RK4 relaxation
is kept as the reference path.
"""

from __future__ import annotations

from . import analysis, scenes, sweep
from .build import random_ball, random_sheet, random_slab, triangular_sheet
from .calibrate import Calibration, CalibrationError, calibrate
from .errors import (
    ConvergenceError,
    EquitissueError,
    InvalidLoadsError,
    InvalidTissueError,
    NoEquilibriumError,
)
from .forces import energy, forces, link_energies, link_forces
from .loads import Loads
from .newton import Workspace
from .observers import Observers
from .plasticity import Plasticity, PlasticityError, PlasticityParams, PlasticRun
from .result import Equilibrium, Reason
from .scenes import force_unit
from .solve import equilibrate, stiffness_matrix
from .tissue import Tissue

__version__ = "0.1.0"

__all__ = [
    "Calibration",
    "CalibrationError",
    "ConvergenceError",
    "EquitissueError",
    "InvalidLoadsError",
    "InvalidTissueError",
    "Equilibrium",
    "Loads",
    "Reason",
    "NoEquilibriumError",
    "Observers",
    "PlasticRun",
    "Plasticity",
    "PlasticityError",
    "PlasticityParams",
    "Tissue",
    "Workspace",
    "__version__",
    "analysis",
    "calibrate",
    "energy",
    "equilibrate",
    "force_unit",
    "forces",
    "link_energies",
    "link_forces",
    "random_ball",
    "random_sheet",
    "random_slab",
    "scenes",
    "stiffness_matrix",
    "sweep",
    "triangular_sheet",
]
