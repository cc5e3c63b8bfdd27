"""Which branch of equilibria a solve is on (``equilibrate(..., continuation="path")``).

Under dead loads the equilibria of a tissue form branches in the load factor ``s`` (the loads
scaled from none, the start, to all of them). Past a limit point (a snap-through, e.g. a local
one in large shear of a soft sheet, ``studies/BENCHMARKS.md``, "Session 11: where the shear's
branch from the start ends") no equilibrium at the full load is connected to the start, and a
direct Newton solve lands on another branch. This module follows the branch from the start
(:func:`follow_branch`, arclength continuation, :mod:`.continuation`) and, for the other modes,
adds a warning to a converged result whose iterates met a Hessian that is not positive definite
(:func:`branch_hint`), the only place where a direct solve can leave the branch.
"""

from __future__ import annotations

import time

import numpy as np

from ..errors import ConvergenceError
from ..loads import Loads
from . import dofs
from .newton import newton
from .result import Equilibrium, Reason, regauged

__all__ = ["PATH_START", "PATH_STEP", "branch_hint", "follow_branch", "met_indefinite", "moves_with_s", "scaled_loads"]


def scaled_loads(loads: Loads, s: float, base: np.ndarray) -> Loads:
    """The loads a fraction ``s`` of the way (load stepping, the path of :func:`follow_branch`).

    Parameters
    ----------
    loads : Loads
        The full loads.
    s : float
        Load factor, 0 (none) to 1 (all).
    base : ndarray (N, 3)
        The start's positions, where prescribed coordinates are at ``s = 0``.

    Returns
    -------
    Loads
        Dead forces and torques times ``s``, targets of prescribed coordinates ``s`` of the way
        from ``base``; constraints, anchors and the rest-length factor as in ``loads``.
    """
    out = loads.copy()
    out.forces = loads.forces * s
    out.torques = loads.torques * s
    out.targets = base + s * (loads.targets - base)
    return out


def moves_with_s(loads: Loads | None) -> bool:
    """Whether :func:`scaled_loads` changes anything: dead forces or torques, or prescribed targets."""
    return loads is not None and bool(loads.forces.any() or loads.torques.any() or loads.has_targets)


#: ``continuation="path"``: the first load fraction where only the loads stiffen a free body's turns.
PATH_START = 1.0 / 256
#: ``continuation="path"``: the first step, a fraction of the load (steps adapt from 1/1000 of it
#: to 4 times it; 1/25, the continuation's default, failed to get round a 1100-cell shear's fold at
#: 10 and 20 F0 where 1/100 located it).
PATH_STEP = 0.01

#: Newton's counters of iterates where the exact Hessian was not positive definite (failed Cholesky,
#: projected, damped, indefinite or trust-region steps).
_INDEFINITE = ("failed_factorizations", "projected_steps", "damped_steps", "indefinite_steps", "trust_steps")


def met_indefinite(result: Equilibrium) -> bool:
    """Whether a Newton solve's iterates met a Hessian that is not positive definite (its counters)."""
    return any(result.stats.get(name, 0) for name in _INDEFINITE)


def branch_hint(result: Equilibrium) -> None:
    """Say so when a converged direct solve crossed iterates whose Hessian was not positive definite.

    There the solve may have left the branch of equilibria connected to the start (snap-through,
    ``studies/BENCHMARKS.md``, "where the shear's branch from the start ends"); only following
    the branch (``continuation="path"``) can tell. With load stepping, any increment's iterates
    count (``stats["indefinite_increments"]``). Sets ``stats["indefinite_iterates"]``.
    """
    if result.method != "newton" or not result.converged:
        return
    met = met_indefinite(result) or result.stats.get("indefinite_increments", 0) > 0
    result.stats["indefinite_iterates"] = bool(met)
    if met:
        result.message += ("; Newton's iterates met a Hessian that is not positive definite, so this "
                           "equilibrium may lie on another branch than the start's (continuation='path' "
                           "follows the start's branch and says where it ends)")


def follow_branch(tissue, loads: Loads | None, kwargs: dict) -> Equilibrium:
    """The equilibrium at the full load on the branch connected to the start (``continuation="path"``).

    Arclength continuation (:func:`~.continuation.continuation`, ``stable_only``, first step
    :data:`PATH_STEP`) of :func:`scaled_loads` from ``s = 0`` (:data:`PATH_START` where only the
    loads stiffen a free body's turns) to 1; then Newton at the full load from the branch's end.

    Parameters
    ----------
    tissue : Tissue
        The start (rest-length factor already applied, as :func:`equitissue.equilibrate` solves).
    loads : Loads or None
        The full loads.
    kwargs : dict
        Newton's options (``tol``, ``linear_solver``, ``planar``, ``gauge``, ...).

    Returns
    -------
    Equilibrium
        Converged on the branch; else not converged, holding the branch's last stable point:
        :attr:`Reason.DIVERGED_UNSTABLE_PATH` where the branch loses stability (limit point,
        bifurcation, or unstable at its first point), ``DIVERGED_MAX_ITER`` where the
        continuation stopped short, ``DIVERGED_LINEAR_SOLVE`` where it could not start.
        ``stats["path_points"]``, ``stats["path_reached"]``; in the start's gauge.
    """
    from .continuation import continuation as trace

    if not moves_with_s(loads):
        return newton(tissue, loads, **kwargs)
    t0 = time.perf_counter()
    fixed = loads.copy()
    fixed.rest_scale = None  # already applied to ``tissue`` (equilibrate): kept at its full value

    def loads_at(s: float) -> Loads:
        return scaled_loads(fixed, s, tissue.positions)

    planar = dofs.is_planar(tissue, loads) if kwargs.get("planar") is None else bool(kwargs["planar"])
    _, soft = dofs.zero_mode_pins(tissue, loads, planar, dofs.free_unknowns(loads, tissue.n_particles, planar))
    first = PATH_START if soft else 0.0  # only the loads stiffen a free body's turns: singular at no load
    try:
        path = trace(tissue, loads_at, first, 1.0, stable_only=True, step=PATH_STEP, tol=kwargs["tol"],
                     planar=planar, linear_solver=kwargs["linear_solver"], progress=False, threads=None)
    except ConvergenceError as exc:
        result = newton(tissue, loads, **{**kwargs, "max_iter": 0})
        result.converged, result.reason = False, Reason.DIVERGED_LINEAR_SOLVE
        result.message = f"continuation='path' could not follow the branch from the start: {exc}"
        return result
    reached = bool(path.parameter[-1] == 1.0 and path.stable.all())
    kept = np.flatnonzero(path.stable)
    last = len(path.parameter) - 1 if reached else (int(kept[-1]) if len(kept) else 0)
    state = path.states[last]
    if reached:
        result = newton(state, loads, **kwargs)
        if result.converged:
            result.message += f" (on the branch from the start, {len(path.parameter)} continuation points)"
    else:
        result = newton(state, loads, **{**kwargs, "max_iter": 0})
        result.converged = False
        result.reason, result.message = _branch_end(path, last)
        if path.stable.all():  # stopped short, still stable: how close to losing stability?
            result.message += _softening(path, last, loads_at, planar)
    result.stats["path_points"] = len(path.parameter)
    result.stats["path_reached"] = float(path.parameter[last])
    result.iterations += int(path.iterations.sum())
    result.wall_time = time.perf_counter() - t0
    return regauged(result, tissue, loads) if kwargs.get("gauge", True) else result


def _softening(path, last: int, loads_at, planar: bool) -> str:
    """The lowest Hessian eigenvalue at the path's point ``last`` against its first point's (a clause)."""
    from .stability import check_stability

    ends = [check_stability(path.states[i], loads_at(float(path.parameter[i])), planar=planar).lowest_eigenvalue
            for i in (0, last)]
    close = " (close to a limit point or bifurcation)" if 0 <= ends[1] < 0.1 * ends[0] else ""
    return (f"; the lowest Hessian eigenvalue there is {ends[1]:.3g}, at the first point {ends[0]:.3g}"
            f"{close}")


def _branch_end(path, last: int) -> tuple[Reason, str]:
    """Why the branch from the start does not reach the full load: the reason and one sentence."""
    s = float(path.parameter[last])
    if path.stable.all():
        return Reason.DIVERGED_MAX_ITER, (f"continuation='path' stopped at {s:.6g} of the load, still stable: "
                                          f"{path.message}")
    if not path.stable[0]:
        return Reason.DIVERGED_UNSTABLE_PATH, (
            f"the branch of equilibria from the start is not stable at its first point, {s:.6g} of the load "
            f"(dead compressive loads on a free body, for instance): no stable equilibrium is connected to the "
            f"start; the state returned is that point. Displacement control (scenes.stretch), clamps or "
            f"stable=True give a stable state")
    lost = float(path.parameter[np.flatnonzero(~path.stable)[0]])
    head = f"the branch of equilibria from the start loses stability at {lost:.6g} of the load"
    tail = f"the state returned is the branch's last stable point, at {s:.6g} of the load"
    if len(path.bifurcations) and not len(path.limit_points):
        return Reason.DIVERGED_UNSTABLE_PATH, (
            f"{head} (a bifurcation: buckling, for instance); {tail}. Past it the start's branch goes on "
            f"unstable (a direct solve, continuation='auto', returns it with stable=False); stable=True steps "
            f"onto a stable branch, et.continuation(...).branch(i) follows the branches that cross")
    if not len(path.limit_points):
        return Reason.DIVERGED_UNSTABLE_PATH, (
            f"{head} (where exactly was not located); {tail}. A direct solve (continuation='auto') may "
            f"return an equilibrium of another branch")
    return Reason.DIVERGED_UNSTABLE_PATH, (
        f"{head} (a limit point: the sample snaps through): no equilibrium at the full load is connected "
        f"to the start; {tail}. A direct solve (continuation='auto') returns an equilibrium of another "
        f"branch; under displacement control (scenes.stretch, scenes.shear_displacement) the branch may go "
        f"on where dead loads snap")
