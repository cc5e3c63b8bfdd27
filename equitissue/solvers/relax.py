"""The paper's reference relaxer: overdamped dynamics integrated by RK4.

Eqs ``relaxF`` and ``relaxM``: ``dr_i/dt = P_i F_i``, ``dphi_i/dt = Q_i M_i``,
with forces and torques from the hand-written :func:`equitissue.forces` (not
the generated kernels), orientations ``R_i = R(phi_i) R_i(t_n)`` with the
rotation vector ``phi`` re-based to zero after every step (so it never
winds past pi). Fourth-order Runge-Kutta, stopped on the same criterion as
Newton: max over particles of ``|P_i F_i|`` and ``|Q_i M_i|`` below ``tol``.
"""

from __future__ import annotations

import time

import numpy as np

from ..loads import Loads
from ..mechanics.geometry import expmap
from ..mechanics.paper_form import energy as total_energy
from ..mechanics.paper_form import force_law
from .result import Equilibrium, Reason, Stop, StopRule, equilibrium

__all__ = ["rk4", "stable_step"]


def stable_step(tissue, loads: Loads | None = None, safety: float = 0.9) -> float:
    """A time step for which RK4 is stable on the linearised relaxation.

    Gershgorin bound on the largest eigenvalue of the stiffness matrix from
    per-link stiffness bounds (stretch ``k3``, bending ``k1`` through the
    ``1/d`` lever arms, twist ``k2``) and anchors ``k0``; RK4's real
    stability interval is ``h lambda < 2.785``.

    Parameters
    ----------
    tissue : Tissue
        The state (link lengths, stiffnesses).
    loads : Loads, optional
        Anchors add their ``k0``.
    safety : float, default 0.9
        Fraction of the stability limit.

    Returns
    -------
    float
        Time step in model time units.
    """
    d = np.maximum(tissue.link_lengths(), 1e-12)
    inv = 1.0 / d
    trans = 2 * (tissue.k3 + 4 * tissue.k1 * inv * inv) + 2 * 2 * tissue.k1 * inv
    rot = 2 * (tissue.k1 + 2 * tissue.k2) + 2 * 2 * tissue.k1 * inv + 2 * tissue.k1
    n = tissue.n_particles
    bound = np.maximum(np.bincount(tissue.links.ravel(), np.repeat(trans, 2), n),
                       np.bincount(tissue.links.ravel(), np.repeat(rot, 2), n))
    if loads is not None:
        bound = bound + loads.anchor_stiffness
    lam = float(bound.max(initial=0.0))
    return safety * 2.785 / lam if lam > 0 else 1.0


def _residual(F: np.ndarray, M: np.ndarray) -> float:
    return float(max(np.linalg.norm(F, axis=1).max(initial=0.0), np.linalg.norm(M, axis=1).max(initial=0.0)))


def rk4(
    tissue,
    loads: Loads | None = None,
    *,
    tol: float = 1e-10,
    dt: float | None = None,
    max_steps: int = 1_000_000,
    max_time: float | None = None,
    record_every: int = 100,
    callback=None,
    gauge: bool = True,
    twist_rule: str = "energy",
) -> Equilibrium:
    """Relax to equilibrium with the paper's RK4 scheme (see module docstring).

    Parameters
    ----------
    dt : float, optional
        Time step (model time units); default :func:`stable_step`.
    max_steps, max_time : bound the run (steps, wall seconds).
    gauge : bool, default True
        Remove the zero-mode rigid motion relative to ``tissue`` (:mod:`.gauge`).
    twist_rule : {"energy", "reference"}, default "energy"
        Twist torque of the relaxation (:func:`equitissue.forces`):
        ``"reference"`` projects the normals perpendicular to the link first,
        as the authors' public code does (no energy; RK4 only); the final
        residual is measured with the same rule.
    record_every : int
        Store the residual in ``history`` every this many steps.
    """
    t_start = time.perf_counter()
    loads = Loads(tissue) if loads is None else loads
    loads.check(tissue)
    h = stable_step(tissue, loads) if dt is None else float(dt)
    work = tissue.copy()
    if loads.has_targets:  # displacement control: prescribed coordinates start at their targets
        work.positions = loads.prescribed(work.positions)
    history: list[float] = []
    law = force_law(loads, twist_rule=twist_rule)  # loads checked above, once

    def rates(P, R0, phi):
        work.positions = P
        work.orientations = expmap(phi) @ R0
        return law(work)

    stop_rule = StopRule(tol, max_steps, "max_steps", Reason.DIVERGED_MAX_STEPS, max_time, callback, t_start)
    step = 0
    F, M = rates(work.positions.copy(), work.orientations.copy(), np.zeros((tissue.n_particles, 3)))
    for step in range(max_steps + 1):
        res = _residual(F, M)
        if step % record_every == 0:
            history.append(res)
        stop = stop_rule(step, res, work)
        if stop is not None:
            break
        P, R0 = work.positions.copy(), work.orientations.copy()
        zero = np.zeros_like(P)
        k1F, k1M = F, M
        k2F, k2M = rates(P + 0.5 * h * k1F, R0, zero + 0.5 * h * k1M)
        k3F, k3M = rates(P + 0.5 * h * k2F, R0, zero + 0.5 * h * k2M)
        k4F, k4M = rates(P + h * k3F, R0, zero + h * k3M)
        F, M = rates(P + h / 6 * (k1F + 2 * k2F + 2 * k3F + k4F), R0,
                     h / 6 * (k1M + 2 * k2M + 2 * k3M + k4M))
    if history and history[-1] != res:
        history.append(res)
    reason, message = stop
    if reason is Reason.DIVERGED_NAN:
        message += f" at step {step} (dt = {h:.3g})"
    return equilibrium(tissue, work, loads, Stop(reason, message, step, history, tol), dict(
        dofs=int(loads.free_translation.sum() + loads.free_rotation.sum()), energy=total_energy(work, loads),
        timings={"forces": time.perf_counter() - t_start}, method="rk4", linear_solver=None, planar=False,
        stats={"dt": h, "steps": step}, started=t_start, twist_rule=twist_rule), gauge=gauge)
