"""Exact derivatives of equilibria with respect to the stiffnesses, and linear response.

At an equilibrium ``grad Pi(x; k) = 0`` (paper section "Mechanical
equilibrium", eqs ``relaxF``, ``relaxM``). Differentiating with respect to a
parameter ``k``::

    K dx/dk = -d(grad Pi)/dk

with ``K`` the Hessian at the equilibrium (:func:`equitissue.stiffness_matrix`).
The link energy is linear in ``k1``, ``k2``, ``k3`` link by link (eqs
``Mbend``, ``Mtorque``, ``Fpara``), so ``d(grad Pi)/dk`` is the gradient of
the link energies with unit stiffness in that term and zero in the others;
the loads do not depend on ``k``. One solve with ``K`` per parameter gives
``dx/dk`` exactly, not by finite differences of whole solves.

This is the linear algebra behind the derivatives of the moduli
(:mod:`equitissue.analysis.moduli`, ``sensitivities=...``) and so behind
:func:`equitissue.calibrate`. Units: positions in cell sizes, rotations in
radians, ``k1``, ``k2`` in ``k3 d0^2``, ``k3`` force per length, forces in
``F0 = k3 d0``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from ..errors import require_tissue
from ..loads import Loads
from ..mechanics.law import STIFFNESSES
from ..mechanics.terms import link_terms
from ..solvers import dofs
from ..solvers.assembly import POSITION, ROTATION, DofLayout
from ..solvers.linsolve import FactorizationError, make_solver
from ..solvers.result import Equilibrium
from ..solvers.stiffness import stiffness_matrix

__all__ = ["PARAMETERS", "equilibrium_sensitivity", "linear_response", "sensitivity_series"]

#: Stiffness parameters the energy is linear in (eqs ``Mbend``, ``Mtorque``, ``Fpara``).
PARAMETERS = STIFFNESSES


def _unit_gradient(tissue, layout: DofLayout, parameter: str, planar: bool) -> np.ndarray:
    """``d(grad Pi)/dk`` per particle block (N, b) for a uniform change of ``parameter``."""
    unit = tissue.copy()
    for name in PARAMETERS:
        setattr(unit, name, np.full(tissue.n_links, 1.0 if name == parameter else 0.0))
    terms = link_terms(unit, planar=planar, twist=parameter == "k2", order=1)
    return layout.gradient(terms.g)


def _solve_pinned(K, rhs: np.ndarray, pinned: np.ndarray) -> np.ndarray:
    """Solve ``K x = rhs`` with the unknowns ``pinned`` held at 0 (removes zero modes)."""
    keep = np.ones(K.shape[0], bool)
    keep[pinned] = False
    Kr = K[keep][:, keep].tocsc()
    x = np.zeros_like(rhs)
    try:
        solver = make_solver("auto", int(keep.sum()))
        solver.factor(Kr)
    except FactorizationError:
        solver = make_solver("superlu", int(keep.sum()))
        solver.factor(Kr)
    x[keep] = solver.solve(rhs[keep])
    return x


def _split(layout: DofLayout, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Positions and rotations (N, 3) each from a free-unknown vector (zeros where not solved)."""
    b = layout.b
    p = len(POSITION[b])
    blocks = layout.expand(x)
    dr = np.zeros((layout.n_particles, 3))
    dth = np.zeros((layout.n_particles, 3))
    dr[:, POSITION[b]] = blocks[:, :p]
    dth[:, ROTATION[b]] = blocks[:, p:]
    return dr, dth


def _rigid_modes(tissue, layout: DofLayout) -> np.ndarray:
    """Rigid translations and rotations (about the centroid) as free-unknown vectors, columns."""
    b = layout.b
    p = len(POSITION[b])
    r = tissue.positions - tissue.positions.mean(axis=0)
    modes = []
    for axis in (POSITION[b] if b == 3 else range(3)):
        pos = np.zeros_like(r)
        pos[:, axis] = 1.0
        modes.append((pos, np.zeros_like(r)))
    for axis in ROTATION[b]:
        a = np.zeros(3)
        a[axis] = 1.0
        modes.append((np.cross(a, r), np.tile(a, (tissue.n_particles, 1))))
    cols = []
    for pos, rot in modes:
        blocks = np.zeros((tissue.n_particles, b))
        blocks[:, :p] = pos[:, POSITION[b]]
        blocks[:, p:] = rot[:, ROTATION[b]]
        cols.append(layout.restrict(blocks))
    return np.column_stack(cols)


def _zero_modes(K, modes: np.ndarray, rtol: float = 1e-9) -> np.ndarray:
    """Orthonormal basis of the rigid modes that ``K`` does not resist (``|K v|`` below ``rtol |K| |v|``)."""
    scale = float(abs(K).max()) if K.nnz else 1.0
    keep = [v for v in modes.T if np.linalg.norm(v) > 0
            and np.linalg.norm(K @ v) <= rtol * scale * np.linalg.norm(v)]
    if not keep:
        return np.zeros((modes.shape[0], 0))
    q, _ = np.linalg.qr(np.column_stack(keep))
    return q


def linear_response(tissue, loads: Loads, *, pin_rigid: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """First-order response ``dx = K^-1 f`` to the external forces of ``loads``.

    ``K`` is the Hessian of ``Pi`` at the current state of ``tissue``
    (:func:`equitissue.stiffness_matrix`, eq ``fix1`` anchors included) and
    ``f`` the dead forces of ``loads`` (eq ``extforce``; torques are not
    applied). At a stress-free state this is the exact linear-elastic
    response: the tangent (zero-load) stiffness of the sample.

    By default no zero mode is pinned: the loads' constraints or anchors must
    hold the sample (e.g. the clamp of :func:`equitissue.scenes.plate_bending`).
    With ``pin_rigid=True`` a free (or sliding) sample is allowed: the
    rigid motions ``K`` does not resist are found among the translations and
    the rotations about the centroid, the part of ``f`` along them is removed
    (a self-equilibrated load such as eq ``uniax``'s has none, up to the
    small net torque of stripes whose mean y differ, which the nonlinear
    equilibrium balances by a rigid rotation), the unknowns the Newton solver
    pins (:func:`equitissue.dofs.zero_mode_pins`) are held at 0, and the
    full system is checked. The result is exact up to a rigid motion; the
    rigid motion that best fits the displacements (least squares) is then
    subtracted, so that gauges comparing particle sets of different mean
    position see no rigid rotation.

    Parameters
    ----------
    tissue : Tissue
        The state the response is taken at (not modified).
    loads : Loads
        Forces (model units, ``F0 = k3 d0``), constraints and anchors.
    pin_rigid : bool, default False
        Remove the rigid-body zero modes (see above).

    Returns
    -------
    dr, dtheta : ndarray (N, 3)
        Displacements (cell sizes) and infinitesimal rotations (radians);
        zero on the unknowns the loads fix, and for the rotations a planar
        scene does not solve.

    Raises
    ------
    FactorizationError
        ``K`` is singular (a rigid motion is not held by the loads and
        ``pin_rigid`` is False), or the pinned solve does not satisfy the
        full system.
    """
    require_tissue(tissue, "linear_response")
    K, free, layout = stiffness_matrix(tissue, loads, return_layout=True)
    rhs = np.zeros((tissue.n_particles, layout.b))
    rhs[:, : len(POSITION[layout.b])] = loads.forces[:, POSITION[layout.b]]
    f = layout.restrict(rhs)
    if not pin_rigid:
        return _split(layout, _checked(K, f, _solve_pinned(K, f, np.zeros(0, np.int64))))
    q = _zero_modes(K, _rigid_modes(tissue, layout))
    f = f - q @ (q.T @ f)
    pins, _ = dofs.zero_mode_pins(tissue, loads, layout.planar, free)
    x = _checked(K, f, _solve_pinned(K, f, layout.index[np.flatnonzero(pins.ravel())]))
    return _split(layout, _without_rigid_motion(layout, x, q))


def _checked(K, f: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``x`` if it solves ``K x = f`` to 1e-6 of ``max |f|``, else FactorizationError (singular ``K``)."""
    scale = max(float(np.abs(f).max()), 1e-300)
    if not np.all(np.isfinite(x)) or float(np.abs(K @ x - f).max()) > 1e-6 * scale:
        raise FactorizationError("linear response: the solve does not satisfy K x = f (K singular: a rigid "
                                 "motion not held by the loads, or a zero mode that is not a rigid motion)")
    return x


def _without_rigid_motion(layout: DofLayout, x: np.ndarray, q: np.ndarray) -> np.ndarray:
    """``x`` minus the combination of the zero modes ``q`` that best fits its displacements (least squares)."""
    if q.shape[1] == 0:
        return x
    b = layout.b
    mask = np.zeros((layout.n_particles, b), bool)
    mask[:, : len(POSITION[b])] = True
    pos = layout.restrict(mask)
    coef, *_ = np.linalg.lstsq(q[pos], x[pos], rcond=None)
    return x - q @ coef


def equilibrium_sensitivity(tissue, loads: Loads | None = None,
                            parameters: Sequence[str] = PARAMETERS) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Exact derivatives of an equilibrium with respect to uniform ``k1``, ``k2``, ``k3``.

    At an equilibrium ``grad Pi(x; k) = 0``; differentiating,
    ``K dx/dk = -d(grad Pi)/dk`` with ``K`` the Hessian
    (:func:`equitissue.stiffness_matrix`). The energy ``E_l`` is linear in
    ``k1``, ``k2``, ``k3`` (eqs ``Mbend``, ``Mtorque``, ``Fpara``), so the
    right-hand side is the gradient of the link energies with that stiffness
    set to 1 on every link and the others to 0; the loads do not depend on
    ``k``. Rigid-body zero modes of a free sample (``K`` singular along
    them) are removed by pinning the unknowns the Newton solver pins
    (:func:`equitissue.dofs.zero_mode_pins`): the right-hand side is a sum of
    self-equilibrated link forces (no net force or torque, eq
    ``torq_balance``), so it is orthogonal to those modes and the pinned
    solution is the exact one up to a rigid motion, which no modulus here
    depends on. The full system is checked after the solve.

    Parameters
    ----------
    tissue : Tissue
        A converged equilibrium (``Equilibrium.tissue``).
    loads : Loads
        The loads it is in equilibrium with.
    parameters : sequence of {"k1", "k2", "k3"}
        Which stiffnesses to differentiate by (default all three).

    Returns
    -------
    dict
        ``{name: (dr, dtheta)}``, each (N, 3): derivatives of positions and
        of the (infinitesimal, spatial) rotations. In a planar scene ``k2``
        has no effect (twist drops out) and its derivatives are zero. Units:
        cell sizes (radians for ``dtheta``) per unit of the stiffness
        (``k1``, ``k2`` in ``k3 d0^2``, ``k3`` force per length).

    Raises
    ------
    ValueError
        A name in ``parameters`` is not one of ``k1``, ``k2``, ``k3``.
    FactorizationError
        The pinned solve does not satisfy the full system (right-hand side not
        orthogonal to the zero modes: ``tissue`` is not an equilibrium).
    NoEquilibriumError
        The loads admit no equilibrium (net force on a free body).
    """
    require_tissue(tissue, "equilibrium_sensitivity")
    loads = Loads(tissue) if loads is None else loads
    K, free, layout = stiffness_matrix(tissue, loads, return_layout=True)
    planar = layout.planar
    pins, _ = dofs.zero_mode_pins(tissue, loads, planar, free)
    pinned = layout.index[np.flatnonzero(pins.ravel())]
    out = {}
    for name in parameters:
        if name not in PARAMETERS:
            raise ValueError(f"parameter must be one of {PARAMETERS}, not {name!r}")
        rhs = -layout.restrict(_unit_gradient(tissue, layout, name, planar))
        x = _solve_pinned(K, rhs, pinned)
        scale = max(float(np.abs(rhs).max()), 1e-300)
        if float(np.abs(K @ x - rhs).max()) > 1e-6 * scale:
            raise FactorizationError(f"sensitivity to {name}: the pinned solve does not satisfy the full system "
                                     "(right-hand side not orthogonal to the zero modes)")
        out[name] = _split(layout, x)
    return out


def sensitivity_series(equilibria: Sequence[Equilibrium], loads: Sequence[Loads], parameters: Sequence[str],
                       measure: Callable[[np.ndarray], float]) -> dict[str, np.ndarray]:
    """``d(measure)/dk`` at each equilibrium of a load continuation.

    Parameters
    ----------
    equilibria : sequence of Equilibrium
        Converged equilibria, one per load step.
    loads : sequence of Loads
        The loads of each step (same length).
    parameters : sequence of {"k1", "k2", "k3"}
        Stiffnesses to differentiate by.
    measure : callable
        ``measure(dr) -> float``, linear in the positions (N, 3), applied
        to ``dr/dk`` (e.g. the difference of the mean x of two stripes).

    Returns
    -------
    dict
        ``{name: ndarray (n_steps,)}``: units of ``measure`` per unit of the
        stiffness (:func:`equilibrium_sensitivity`).

    Raises
    ------
    FactorizationError
        An equilibrium is not one (see :func:`equilibrium_sensitivity`).
    """
    out = {name: np.zeros(len(equilibria)) for name in parameters}
    for j, (eq, ld) in enumerate(zip(equilibria, loads, strict=True)):
        sens = equilibrium_sensitivity(eq.tissue, ld, parameters)
        for name in parameters:
            out[name][j] = measure(sens[name][0])
    return out
