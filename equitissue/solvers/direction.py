"""The Newton direction, with guaranteed-descent fallbacks.

The exact Hessian of ``Pi`` is tried first. Where it is indefinite
(compressed or buckling links) or its factorisation fails, the direction
falls back to the Hessian with every link's local block projected onto the
positive semidefinite cone, then to Levenberg-Marquardt damping
(``K + mu I``, ``mu`` from ``1e-10`` to ``1e-2`` of the mean diagonal): each
accepted direction descends (``g.s < 0``). At a stress-free start, rigid
rotations that only the loads stiffen are handled by
:func:`soft_rotation_step`.
"""

from __future__ import annotations

import numpy as np

from ..mechanics.terms import project_psd
from . import dofs
from .linsolve import FactorizationError
from .problem import Problem

__all__ = ["LADDER", "descent_direction", "soft_rotation_step"]

#: The fallback ladder, in order.
LADDER = ("exact", "projected", "damped")
_DAMPING = (1e-10, 1e-8, 1e-6, 1e-4, 1e-2)


def descent_direction(prob: Problem, H: np.ndarray, g: np.ndarray, rtol: float, start: str,
                      clamp: np.ndarray) -> tuple[np.ndarray, str]:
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
        with record.phase("assembly"):
            K = prob.layout.matrix(H if mode == "exact" else Hp, prob.anchor_diag, clamp)
        shifts = [0.0] if mode != "damped" else [s * float(np.abs(K.diagonal()).mean()) for s in _DAMPING]
        for shift in shifts:
            step = _solve(prob, K, shift, g, rtol, clamp)
            if step is not None and np.all(np.isfinite(step)) and float(g @ step) < 0:
                if mode != "exact":
                    record.stats[f"{mode}_steps"] += 1
                return step, mode
    raise FactorizationError("no descent direction: factorisation failed even with damping")


def _solve(prob: Problem, K, shift: float, g: np.ndarray, rtol: float, clamp: np.ndarray) -> np.ndarray | None:
    """Factorise ``K + shift I`` (kept in the workspace's memory) and solve; None if it fails."""
    record = prob.record
    try:
        with record.phase("factorization"):
            prob.solver.factor(K, shift, pattern=prob.layout)
        record.stats["factorizations"] += 1
        if prob.reuse:
            prob.workspace.memory.record(prob.layout, clamp, prob.tissue, K, shift)
        with record.phase("solve"):
            return prob.solver.solve(-g, rtol)
    except FactorizationError:
        record.stats["failed_factorizations"] += 1
        prob.workspace.memory.forget()
        return None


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
