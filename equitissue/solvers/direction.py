"""The Newton direction, with guaranteed-descent fallbacks.

The exact Hessian of ``Pi`` is tried first. Where it is indefinite and
the solve follows saddles (``NewtonOptions.follow_saddles``, the default:
the equilibrium connected to the start may be a saddle, e.g. a free body
under dead compression), the exact Newton step of the indefinite system is
returned as mode ``"indefinite"`` (CHOLMOD's LDL' or an LU), to be accepted
by a line search on the residual (:func:`~.linesearch.residual_line_search`).
Otherwise, and where that fails, where it is indefinite
(compressed or buckling links) or its factorisation fails, the direction
falls back to the Hessian with every link's local block projected onto the
positive semidefinite cone, then to Levenberg-Marquardt damping
(``K + mu I``, ``mu`` from ``1e-10`` to ``1e-2`` of the mean diagonal): each
accepted direction descends (``g.s < 0``). At a stress-free start, rigid
rotations that only the loads stiffen are handled by
:func:`soft_rotation_step`.
"""

from __future__ import annotations

import contextlib

import numpy as np

from ..mechanics.terms import project_psd
from . import dofs, threads
from .linsolve import FactorizationError
from .problem import Problem

__all__ = ["LADDER", "descent_direction", "one_thread", "soft_rotation_step"]

#: The fallback ladder, in order.
LADDER = ("exact", "projected", "damped")
_DAMPING = (1e-10, 1e-8, 1e-6, 1e-4, 1e-2)


def descent_direction(prob: Problem, H: np.ndarray, g: np.ndarray, rtol: float, start: str,
                      clamp: np.ndarray, saddles: bool = False, exact=None) -> tuple[np.ndarray, str]:
    """The Newton direction ``-K^-1 g``, down the fallback ladder from ``start``.

    Parameters
    ----------
    prob : Problem
        The solve (layout, solver, workspace, record).
    H : ndarray (L, m, m)
        Local link Hessians at the current state.
    g : ndarray (n,)
        Gradient on the free unknowns, pinned ones zeroed.
    rtol : float
        Relative tolerance for iterative solvers.
    start : {"exact", "projected", "damped"}
        First rung of :data:`LADDER`.
    clamp : ndarray of int
        Free-unknown indices held fixed (zero-mode pins, soft rotations).
    saddles : bool, default False
        Where the exact Hessian is indefinite, return its exact Newton step
        (mode ``"indefinite"``) instead of descending.
    exact : scipy.sparse matrix, optional
        The exact Hessian already assembled from ``H`` with ``clamp`` (not
        assembled again).

    Returns
    -------
    step : ndarray (n,)
        A descent direction (translations in cell sizes, rotations in rad).
    mode : str
        The rung that produced it.

    Raises
    ------
    FactorizationError
        No rung gave a descent direction.
    """
    record, solver = prob.record, prob.solver
    hint = getattr(solver, "set_rigid_modes", None)
    if hint is not None:  # iterative solvers use the rigid-body modes as near-null space
        V = dofs.rigid_modes(prob.tissue.positions, prob.planar)
        hint(V.reshape(-1, V.shape[2])[prob.layout.free.ravel()])
    Hp = None
    for mode in LADDER[LADDER.index(start):]:
        if mode != "exact" and Hp is None:
            with record.phase("projection"):
                Hp = project_psd(H)
        if mode == "exact" and exact is not None:
            K = exact
        else:
            with record.phase("assembly"):
                K = prob.layout.matrix(H if mode == "exact" else Hp, prob.anchor_diag, clamp)
        shifts = [0.0] if mode != "damped" else [s * float(np.abs(K.diagonal()).mean()) for s in _DAMPING]
        for shift in shifts:
            step = _solve(prob, K, shift, g, rtol, clamp)
            if step is not None and np.all(np.isfinite(step)) and float(g @ step) < 0:
                if mode != "exact":
                    record.stats[f"{mode}_steps"] += 1
                return step, mode
        if mode == "exact" and saddles:
            step = _indefinite(prob, K, g, step)
            if step is not None:
                record.stats["indefinite_steps"] += 1
                return step, "indefinite"
    raise FactorizationError("no descent direction: factorisation failed even with damping")


def one_thread(n_unknowns: int):
    """The thread limit of single right-hand-side solves (Newton step, trust-region CG) of ``n_unknowns``.

    Triangular solves with a kept factor and CG's vector operations are
    memory bound: a second BLAS / OpenMP thread never made them faster, and
    on a loaded two-core machine it made each plate CG iteration (N = 1e4,
    6N) about 5x slower (``studies/BENCHMARKS.md``, "Session 6"). The
    factorisations keep the solve's setting. Below
    :data:`~.threads.SINGLE_THREAD_BELOW` unknowns the default solve runs on
    one thread already (:func:`~.threads.for_unknowns`) and no pool is touched.

    Parameters
    ----------
    n_unknowns : int
        Size of the system.

    Returns
    -------
    context manager
    """
    return threads.limited(1) if n_unknowns >= threads.SINGLE_THREAD_BELOW else contextlib.nullcontext()


def _solve(prob: Problem, K, shift: float, g: np.ndarray, rtol: float, clamp: np.ndarray) -> np.ndarray | None:
    """Factorise ``K + shift I`` (kept in the workspace's memory) and solve; None if it fails."""
    record = prob.record
    try:
        with record.phase("factorization"):
            prob.solver.factor(K, shift, pattern=prob.layout)
        record.stats["factorizations"] += 1
        if prob.reuse:
            prob.workspace.memory.record(prob.layout, clamp, prob.tissue, K, shift)
        with record.phase("solve"), one_thread(len(g)):
            return prob.solver.solve(-g, rtol)
    except FactorizationError:
        record.stats["failed_factorizations"] += 1
        prob.workspace.memory.forget()
        return None


def _indefinite(prob: Problem, K, g: np.ndarray, step: np.ndarray | None) -> np.ndarray | None:
    """The exact Newton step ``-K^-1 g`` of an indefinite ``K``: the one already
    solved (an LU that gave a non-descent step), or by the backend's
    ``factor_indefinite``; None if neither works."""
    if step is not None:
        return step if np.all(np.isfinite(step)) else None
    factor = getattr(prob.solver, "factor_indefinite", None)
    if factor is None:
        return None
    try:
        with prob.record.phase("factorization"):
            solve, _ = factor(K, pattern=prob.layout)
        prob.record.stats["indefinite_factorizations"] += 1
        with prob.record.phase("solve"):
            step = np.asarray(solve(-g)).ravel()
    except FactorizationError:
        return None
    return step if np.all(np.isfinite(step)) else None


def soft_rotation_step(step: np.ndarray, g: np.ndarray, soft) -> np.ndarray:
    """Add to a pinned step the rigid rotation the loads will stiffen.

    Where the Hessian is singular along rigid rotations ``V`` (no internal
    stress yet) the step is split as ``y + V beta``: ``y`` from the pinned
    solve with the torque imbalance projected out, and the rotation amount
    ``theta = -S^-1 V^T g`` from the load stiffness ``S``: the exact Newton
    step of ``Pi`` plus ``1/2 theta^T S theta`` (the stiffness the rotation
    has at equilibrium). Skipped when ``S`` is not positive definite
    (compressive loads: then the pinned step alone is taken).

    Parameters
    ----------
    step : ndarray (n,)
        The pinned Newton step on the free unknowns.
    g : ndarray (n,)
        The true gradient on the free unknowns.
    soft : list
        ``(clamp, rows, V, S)`` per soft component (:meth:`Problem.soft_clamps`).

    Returns
    -------
    ndarray (n,)
        The step with the rotations added.
    """
    for _, rows, V, S in soft:
        if np.linalg.eigvalsh(S).min() <= 0:
            continue
        M = np.linalg.inv(V.T @ V)
        theta = -np.linalg.solve(S, V.T @ g[rows])
        step = step.copy()
        step[rows] += V @ (theta - M @ (V.T @ step[rows]))
    return step
