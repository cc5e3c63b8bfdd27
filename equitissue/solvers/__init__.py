"""Mechanical equilibrium (paper section "Mechanical equilibrium").

Data flow, one way: tissue arrays -> generated kernels (:mod:`..mechanics`)
-> sparse assembly (:mod:`.assembly`) -> linear solvers (:mod:`.linsolve`)
-> Newton (:mod:`.newton`, with chord steps in :mod:`.chord` on the kept
factorisation of :mod:`.factor_memory`); :mod:`.dofs` decides the unknowns,
:mod:`.relax` is the paper's RK4 reference, :mod:`.equilibrate` the one entry
point, :mod:`.gauge` removes arbitrary rigid motion, :mod:`.stability` says
whether a result is a minimum. See ``docs/design.md``.
"""

from .continuation import continuation
from .equilibrate import equilibrate
from .gauge import remove_rigid_motion
from .path import Path
from .result import Equilibrium, Reason
from .stability import Stability, check_stability
from .stiffness import stiffness_matrix
from .workspace import Workspace

__all__ = ["Equilibrium", "Path", "Reason", "Stability", "Workspace", "check_stability", "continuation", "equilibrate",
           "remove_rigid_motion", "stiffness_matrix"]
