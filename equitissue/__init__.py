"""equitissue: cell-resolved mechanics of embryonic tissue (Czirok & Isai).

Cells are particles with a position and an orientation, joined by elastic
beams that bend, twist and stretch. Mechanical equilibrium is found by
Newton's method on the sparse stiffness matrix; the paper's RK4 relaxation
is kept as the reference path.

The rooms (``docs/design.md`` draws the map): the domain model at the top
(:mod:`.tissue`, :mod:`.loads`, :mod:`.scenes`, :mod:`.build`), then
:mod:`.mechanics` (forces, energy, generated kernels), :mod:`.solvers`
(``equilibrate``), :mod:`.plasticity` (Gillespie layer), :mod:`.analysis`
(moduli, calibration), :mod:`.io` (files, figures), and the workflows
:mod:`.sweep` and :mod:`.cli`.
"""

from __future__ import annotations

# First: loads CHOLMOD with one-thread OpenMP teams (equitissue/_openmp.py).
from . import _openmp  # noqa: F401

# isort: split
from . import analysis, io, mechanics, plasticity, scenes, solvers, sweep
from .analysis import Calibration, CalibrationError, CalibrationWarning, calibrate
from .build import random_ball, random_sheet, random_slab, triangular_sheet
from .errors import (
    ConvergenceError,
    EquitissueError,
    InvalidLoadsError,
    InvalidTissueError,
    NoEquilibriumError,
)
from .io import checkpoint, plot, progress, vtk
from .loads import Loads
from .mechanics import energy, forces, link_energies, link_forces
from .plasticity import (
    Division,
    Extrusion,
    Observers,
    Plasticity,
    PlasticityError,
    PlasticityParams,
    PlasticRun,
    observers,
)
from .scenes import force_unit
from .solvers import (
    Equilibrium,
    Path,
    Reason,
    Stability,
    Workspace,
    check_stability,
    continuation,
    equilibrate,
    linsolve,
    remove_rigid_motion,
    stiffness_matrix,
)
from .tissue import Tissue

__version__ = "0.1.0"

__all__ = [
    "Calibration",
    "CalibrationError",
    "CalibrationWarning",
    "ConvergenceError",
    "Division",
    "Equilibrium",
    "EquitissueError",
    "Extrusion",
    "InvalidLoadsError",
    "InvalidTissueError",
    "Loads",
    "NoEquilibriumError",
    "Observers",
    "Path",
    "PlasticRun",
    "Plasticity",
    "PlasticityError",
    "PlasticityParams",
    "Reason",
    "Stability",
    "Tissue",
    "Workspace",
    "__version__",
    "analysis",
    "calibrate",
    "check_stability",
    "checkpoint",
    "continuation",
    "energy",
    "equilibrate",
    "force_unit",
    "forces",
    "io",
    "link_energies",
    "link_forces",
    "linsolve",
    "mechanics",
    "observers",
    "plasticity",
    "plot",
    "progress",
    "random_ball",
    "remove_rigid_motion",
    "random_sheet",
    "random_slab",
    "scenes",
    "solvers",
    "stiffness_matrix",
    "sweep",
    "triangular_sheet",
    "vtk",
]
