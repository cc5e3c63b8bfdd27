"""The result of an equilibrium solve: what happened and why.

Modelled on ``scipy.optimize.OptimizeResult`` and PETSc SNES converged
reasons: a result always says whether it converged, why it stopped and its
residual. An unconverged result is never an equilibrium.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

import numpy as np

__all__ = ["Equilibrium", "Reason"]


class Reason(enum.Enum):
    """Why a solver stopped. Positive values converged, negative did not."""

    CONVERGED_RESIDUAL = 1
    """Max over particles of ``|F_i|`` and ``|M_i|`` (after constraints) <= tol."""
    DIVERGED_MAX_ITER = -1
    """Newton iteration limit ``max_iter`` reached."""
    DIVERGED_LINE_SEARCH = -2
    """No step along the (descent-corrected) Newton direction decreased ``Pi``."""
    DIVERGED_LINEAR_SOLVE = -3
    """The linear solver failed even with damping."""
    DIVERGED_NAN = -4
    """A NaN or infinity appeared in the state or residual."""
    DIVERGED_STAGNATION = -5
    """The residual stopped decreasing at the floating-point floor above ``tol``."""
    DIVERGED_MAX_STEPS = -6
    """RK4: step limit ``max_steps`` reached."""
    DIVERGED_MAX_TIME = -7
    """Wall-time limit ``max_time`` reached."""
    DIVERGED_USER = -8
    """The callback asked to stop."""

    @property
    def converged(self) -> bool:
        """True for the converged reasons (positive values)."""
        return self.value > 0


@dataclass
class Equilibrium:
    """Outcome of :func:`equitissue.equilibrate`.

    Attributes
    ----------
    tissue : Tissue
        A new tissue at the final state (the input is not modified). Only an
        equilibrium if ``converged``.
    converged : bool
        Whether the residual reached ``tol`` (``reason.converged``).
    reason : Reason
        Why the solver stopped.
    message : str
        One human-readable sentence on why it stopped.
    iterations : int
        Newton iterations (RK4: time steps).
    residual : float
        Max over particles of ``|F_i|`` and ``|M_i|`` after constraints (eqs
        ``relaxF``, ``relaxM``), recomputed at the final state with the
        hand-written :func:`equitissue.forces`; forces in ``F0 = k3 d0``,
        torques in ``F0 d0``.
    history : ndarray
        Residual at every iteration (RK4: every ``record_every`` steps).
    dofs : int
        Number of unknowns actually solved (3 per particle in a planar scene,
        6 otherwise, minus eliminated constraints and pinned zero modes).
    reactions : ndarray (N, 3)
        Force each constraint or anchor exerts on its particle; zero elsewhere
        (what the paper's Fig. 5 measures; anchors: eq ``fix1``), in ``F0``.
    reaction_torques : ndarray (N, 3)
        Torque each rotation constraint exerts on its particle, in ``F0 d0``.
    energy : float
        ``Pi`` at the final state (:func:`equitissue.energy`), in ``F0 d0``.
    wall_time : float
        Seconds.
    timings : dict
        Seconds per phase (``kernels``, ``assembly``, ``symbolic``,
        ``factorization``, ``solve``, ``line_search``, ...).
    method, linear_solver : str
        What was used.
    planar : bool
        Whether the planar reduction (x, y, theta_z) was used.
    stats : dict
        Counters: factorisations, descent fallbacks, line-search trials, ...
    """

    tissue: object
    converged: bool
    reason: Reason
    message: str
    iterations: int
    residual: float
    history: np.ndarray
    dofs: int
    reactions: np.ndarray
    reaction_torques: np.ndarray
    energy: float
    wall_time: float
    timings: dict = field(default_factory=dict)
    method: str = "newton"
    linear_solver: str | None = None
    planar: bool = False
    stats: dict = field(default_factory=dict)

    def __repr__(self) -> str:
        solver = f", linear_solver={self.linear_solver!r}" if self.linear_solver else ""
        return (
            f"Equilibrium(converged={self.converged}, reason={self.reason.name}, "
            f"iterations={self.iterations}, residual={self.residual:.3e}, dofs={self.dofs}, "
            f"method={self.method!r}{solver}, wall_time={self.wall_time:.3g}s)"
        )

    def summary(self) -> str:
        """One line: converged, iterations, residual, time.

        Returns
        -------
        str
            E.g. ``"converged (CONVERGED_RESIDUAL) in 5 iterations, residual
            3.1e-12, 300 unknowns, 0.012 s"``.
        """
        return (
            f"{'converged' if self.converged else 'NOT converged'} ({self.reason.name}) in "
            f"{self.iterations} {'iterations' if self.method == 'newton' else 'steps'}, "
            f"residual {self.residual:.2e}, {self.dofs} unknowns, {self.wall_time:.3f} s"
        )
