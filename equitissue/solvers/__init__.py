"""Mechanical equilibrium (paper section "Mechanical equilibrium").

Data flow, one way: tissue arrays -> generated kernels (:mod:`..mechanics`)
-> sparse assembly (:mod:`.assembly`) -> linear solvers (:mod:`.linsolve`)
-> Newton (:mod:`.newton`, with kept factorisations in :mod:`.chord`);
:mod:`.dofs` decides the unknowns, :mod:`.relax` is the paper's RK4
reference, :mod:`.equilibrate` the one entry point. See ``docs/design.md``.
"""

from .equilibrate import equilibrate, stiffness_matrix
from .newton import Workspace
from .result import Equilibrium, Reason

__all__ = ["Equilibrium", "Reason", "Workspace", "equilibrate", "stiffness_matrix"]
