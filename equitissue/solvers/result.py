"""The result of an equilibrium solve: what happened and why.

Modelled on ``scipy.optimize.OptimizeResult`` and PETSc SNES converged
reasons: a result always says whether it converged, why it stopped and its
residual. An unconverged result is never an equilibrium.
"""

from __future__ import annotations

import enum
import time
from dataclasses import dataclass, field

import numpy as np

__all__ = ["Equilibrium", "Reason", "Stop", "StopRule", "equilibrium", "measured", "regauged"]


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
    DIVERGED_UNSTABLE_PATH = -9
    """``continuation="path"``: the branch of equilibria from the start lost stability before the
    full load (a limit point, where it snaps through, or a bifurcation): no stable equilibrium at
    the full load is connected to the start along the load path."""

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
    stability : Stability or None
        Whether the equilibrium is a minimum of ``Pi`` and how it fails to be
        (:class:`equitissue.solvers.stability.Stability`); None when not
        assessed (``equilibrate(stability=False)``, or not converged).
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
    stability: object = None

    @property
    def stable(self) -> bool | None:
        """True: a stable equilibrium (minimum of ``Pi``); False: not (saddle); None: not assessed."""
        return None if self.stability is None else self.stability.stable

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


@dataclass
class Stop:
    """How a solver's iteration ended (input to :func:`equilibrium`).

    Attributes
    ----------
    reason : Reason
        Why it stopped.
    message : str
        One sentence.
    iterations : int
        Newton iterations (RK4: time steps).
    history : list of float
        Residual per iteration (RK4: per ``record_every`` steps).
    tol : float
        The tolerance the residual was tested against.
    """

    reason: Reason
    message: str
    iterations: int
    history: list
    tol: float


@dataclass
class StopRule:
    """The stop tests shared by Newton and RK4, in order: NaN, ``tol``,
    iteration limit, callback, wall time.

    Attributes
    ----------
    tol : float
        Residual tolerance (``F0``; torques ``F0 d0``).
    limit : int
        Iteration (or step) limit.
    limit_name : str
        Its option name for the message (``max_iter``, ``max_steps``).
    limit_reason : Reason
        Reason reported when it is reached.
    max_time : float or None
        Wall-clock limit in seconds.
    callback : callable or None
        ``callback(iteration, residual, tissue) -> bool``; True stops.
    started : float
        ``time.perf_counter()`` at the start of the solve.
    """

    tol: float
    limit: int
    limit_name: str
    limit_reason: Reason
    max_time: float | None
    callback: object
    started: float

    def __call__(self, iteration: int, residual: float, tissue) -> tuple[Reason, str] | None:
        """The reason to stop now, or None to go on.

        Parameters
        ----------
        iteration : int
            The iteration about to be taken (0 first).
        residual : float
            Residual of the current state (``F0``).
        tissue : Tissue
            The current state (passed to the callback).

        Returns
        -------
        tuple of (Reason, str) or None
            Reason and message, or None.
        """
        if not np.isfinite(residual):
            return Reason.DIVERGED_NAN, "residual is NaN or infinite"
        if residual <= self.tol:
            return Reason.CONVERGED_RESIDUAL, f"residual {residual:.3e} <= tol {self.tol:.1e}"
        if iteration == self.limit:
            return self.limit_reason, f"reached {self.limit_name} = {self.limit}"
        if self.callback is not None and self.callback(iteration, residual, tissue):
            return Reason.DIVERGED_USER, "callback requested stop"
        if self.max_time is not None and time.perf_counter() - self.started > self.max_time:
            return Reason.DIVERGED_MAX_TIME, f"exceeded max_time = {self.max_time} s"
        return None


def equilibrium(start, work, loads, stop: Stop, info: dict, gauge: bool = True) -> Equilibrium:
    """The result of a solve, built the same way for every method.

    The residual is recomputed at the final state with the hand-written
    paper-form forces (:func:`equitissue.forces`, eqs ``MA``, ``MB``,
    ``Fpara``, ``torq_balance``) after the constraints; a solver that
    believed it converged but fails that check is reported as
    ``DIVERGED_STAGNATION``. Reactions are what the constraints and anchors
    (eq ``fix1``) exert. With ``gauge`` the final state is first put in the
    rigid-motion gauge of :func:`~.gauge.remove_rigid_motion` relative to
    ``start`` (an exact rigid motion along zero modes: the same equilibrium).

    Parameters
    ----------
    start : Tissue
        The caller's tissue (not modified; the result holds a copy).
    work : Tissue
        The final state.
    loads : Loads
        The loads solved for.
    stop : Stop
        How the iteration ended.
    info : dict
        The remaining :class:`Equilibrium` fields: ``dofs``, ``energy``,
        ``timings``, ``method``, ``linear_solver``, ``planar``, ``stats``,
        ``started`` (``time.perf_counter()`` at the start).
    gauge : bool, default True
        Remove the zero-mode rigid motion relative to ``start``.

    Returns
    -------
    Equilibrium
    """
    from .gauge import remove_rigid_motion

    if gauge:
        # a planar solve kept the scene planar; otherwise the states decide
        work = remove_rigid_motion(start, work, loads, planar=True if info.get("planar") else None)
    info = dict(info)
    residual, reactions, reaction_torques = measured(work, loads, info.pop("twist_rule", "energy"))
    reason, message = stop.reason, stop.message
    if reason.converged and not residual <= stop.tol:
        reason = Reason.DIVERGED_STAGNATION
        message = f"solver residual {stop.history[-1]:.3e} met tol but the paper-form residual is {residual:.3e}"
    final = start.copy()
    final.positions = work.positions.copy()
    final.orientations = work.orientations.copy()
    started = info.pop("started")
    return Equilibrium(
        tissue=final, converged=reason.converged, reason=reason, message=message, iterations=stop.iterations,
        residual=residual, history=np.array(stop.history), reactions=reactions, reaction_torques=reaction_torques,
        wall_time=time.perf_counter() - started, **info)


def measured(state, loads, twist_rule: str = "energy") -> tuple[float, np.ndarray, np.ndarray]:
    """Residual, reactions and reaction torques of a state, from the paper-form forces.

    Parameters
    ----------
    state : Tissue
        The state.
    loads : Loads
        Loads and constraints.
    twist_rule : {"energy", "reference"}
        Twist torque convention of the paper-form forces.

    Returns
    -------
    residual : float
        Max over particles of ``|F_i|`` and ``|M_i|`` after the constraints (``F0``).
    reactions : ndarray (N, 3)
        Forces the anchors (eq ``fix1``) and fixed translations exert (``F0``).
    reaction_torques : ndarray (N, 3)
        Torques the locked rotations exert (``F0 d0``).
    """
    from ..mechanics.paper_form import forces as paper_forces

    F_net, M_net = paper_forces(state, loads, constrained=False, twist_rule=twist_rule)
    residual = float(max(np.linalg.norm(F_net * loads.free_translation, axis=1).max(initial=0.0),
                         np.linalg.norm(M_net * loads.free_rotation, axis=1).max(initial=0.0)))
    reactions = loads.anchor_forces(state.positions) - F_net * ~loads.free_translation
    return residual, reactions, -M_net * ~loads.free_rotation


def regauged(result: Equilibrium, start, loads) -> Equilibrium:
    """``result`` with its state put in the gauge of ``start`` (residual and reactions measured again).

    Parameters
    ----------
    result : Equilibrium
        A result whose state may carry a zero-mode rigid motion relative to ``start``.
    start : Tissue
        The reference state.
    loads : Loads
        Decide which rigid motions are zero modes.

    Returns
    -------
    Equilibrium
        The same object, updated in place.
    """
    from .gauge import remove_rigid_motion

    result.tissue = remove_rigid_motion(start, result.tissue, loads)
    result.residual, result.reactions, result.reaction_torques = measured(result.tissue, loads)
    return result
