"""Which unknowns a scene needs: planar detection, constraints, zero modes.

* A planar scene (all z = 0, ``t`` in-plane, ``n = +-e_z``, in-plane forces,
  torques only about z) stays planar; its unknowns are ``(x, y, theta_z)``
  per particle (3N instead of 6N).
* Constraints (the projectors ``P_i``, ``Q_i`` of eqs ``relaxF``,
  ``relaxM``) remove unknowns; they are eliminated, not penalised.
* Zero modes: each connected component that is free to translate (no
  anchor, no fixed translation along that axis) has exact translational zero
  modes; a component with no external force and no anchor also has
  rotational ones (anchor springs, eq ``fix1``, count as holding their
  particle's translation). They are removed by pinning a well-conditioned set of
  unknowns (pivoted QR of the rigid-body modes). Because internal forces
  conserve momentum and angular momentum, the pinned unknowns carry no
  force at equilibrium, so the result is the true equilibrium (the residual
  is checked on all unknowns, pinned ones included). A net external force on
  a free component has no equilibrium: :class:`NoEquilibriumError`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import NoEquilibriumError
from ..mechanics.geometry import expmap
from .assembly import POSITION, ROTATION

__all__ = ["SoftRotation", "free_unknowns", "gauge_motions", "is_planar", "rigid_modes", "rotation_stiffness",
           "zero_mode_pins"]

_PLANAR_TOL = 1e-12


def is_planar(tissue, loads) -> bool:
    """True if the scene stays in the z = 0 plane (see module docstring).

    Parameters
    ----------
    tissue : Tissue
        Positions, orientations and link frames are checked.
    loads : Loads or None
        Forces must be in-plane, torques about z, anchors in the plane.

    Returns
    -------
    bool
    """
    if tissue.n_particles == 0:
        return False
    if np.abs(tissue.positions[:, 2]).max() > _PLANAR_TOL:
        return False
    R = tissue.orientations
    # Orientations must be rotations about z (so body-frame vectors stay in plane).
    if np.abs(R[:, 2, :2]).max() > _PLANAR_TOL or np.abs(R[:, :2, 2]).max() > _PLANAR_TOL:
        return False
    if tissue.n_links:
        # a rotation about z keeps in-plane vectors in plane and e_z on e_z:
        # the body-frame t0 and n0 decide
        t0, n0 = tissue.t0, tissue.n0
        if np.abs(t0[:, :, 2]).max() > _PLANAR_TOL or np.abs(n0[:, :, 2]).min() < 1.0 - _PLANAR_TOL:
            return False
    return loads is None or loads.in_plane(_PLANAR_TOL)


def free_unknowns(loads, n_particles: int, planar: bool) -> np.ndarray:
    """Boolean (N, b) mask of unknowns allowed by the constraints.

    Parameters
    ----------
    loads : Loads or None
        Their ``free_translation`` / ``free_rotation`` masks (None: all free).
    n_particles : int
        N.
    planar : bool
        Block ``(x, y, theta_z)`` (b = 3) or all six (b = 6).

    Returns
    -------
    ndarray (N, b) of bool
    """
    b = 3 if planar else 6
    free = np.ones((n_particles, b), dtype=bool)
    if loads is not None:
        p = len(POSITION[b])
        free[:, :p] = loads.free_translation[:, POSITION[b]]
        free[:, p:] = loads.free_rotation[:, ROTATION[b]]
    return free


def rigid_modes(positions: np.ndarray, planar: bool, center: np.ndarray | None = None) -> np.ndarray:
    """Rigid-body modes per particle block: (N, b, k), k = 3 (planar) or 6.

    Translations along each axis, and rotations about each axis through
    ``center`` (displacement ``omega x (r - c)``, rotation ``omega``).

    Parameters
    ----------
    positions : ndarray (N, 3)
        Particle positions.
    planar : bool
        Blocks ``(x, y, theta_z)`` with modes x, y, theta_z (k = 3), or six.
    center : ndarray (3,), optional
        Rotation centre; default the centroid.

    Returns
    -------
    ndarray (N, b, k)
    """
    n = len(positions)
    c = positions.mean(axis=0) if center is None else center
    r = positions - c
    if planar:
        V = np.zeros((n, 3, 3))
        V[:, 0, 0] = 1.0
        V[:, 1, 1] = 1.0
        V[:, 0, 2] = -r[:, 1]
        V[:, 1, 2] = r[:, 0]
        V[:, 2, 2] = 1.0
        return V
    V = np.zeros((n, 6, 6))
    for k in range(3):
        V[:, k, k] = 1.0
        omega = np.zeros(3)
        omega[k] = 1.0
        V[:, :3, 3 + k] = np.cross(omega, r)
        V[:, 3 + k, 3 + k] = 1.0
    return V


@dataclass
class SoftRotation:
    """Rigid rotations of a loaded component that only the loads stiffen.

    At a state without internal stress (e.g. the stress-free start) the
    stiffness matrix is singular along them; the Newton solver then pins
    ``dofs`` for that iteration (:func:`rotation_stiffness`).
    """

    members: np.ndarray
    dofs: np.ndarray  # flat indices (particle * b + component) to pin
    axes: np.ndarray  # (3, k) rotation axes (planar: e_z)


def zero_mode_pins(tissue, loads, planar: bool, free: np.ndarray) -> tuple[np.ndarray, list[SoftRotation]]:
    """Unknowns to pin so that the stiffness matrix has no rigid-body zero modes.

    Parameters
    ----------
    tissue : Tissue
        The state (links decide the connected components).
    loads : Loads or None
        Forces, torques, anchors and constraints.
    planar : bool
        Planar unknowns.
    free : ndarray (N, b) of bool
        Unknowns allowed by the constraints (:func:`free_unknowns`).

    Returns
    -------
    pins : ndarray (N, b) of bool
        Pinned unknowns (a subset of ``free``).
    soft : list of SoftRotation
        Rotations of loaded components that are stiffened only by the loads.

    Raises
    ------
    NoEquilibriumError
        If a component free to translate carries a net external force, or a
        particle free to rotate, with nothing resisting it, carries a torque.
    """
    n = tissue.n_particles
    b = free.shape[1]
    p = len(POSITION[b])
    pins = _floppy_rotations(tissue, loads, free, p)
    forces = np.zeros((n, 3)) if loads is None else loads.forces
    torques = np.zeros((n, 3)) if loads is None else loads.torques
    anchored = np.zeros(n, bool) if loads is None else loads.anchor_stiffness > 0
    load = np.concatenate([forces[:, POSITION[b]], torques[:, ROTATION[b]]], axis=1)
    scale = max(np.abs(forces).sum(), np.abs(torques).sum(), 1e-300)
    loaded = np.any(forces != 0, axis=1) | np.any(torques != 0, axis=1)
    soft = []
    for comp, members in enumerate(_components(tissue)):
        at = rows_of(members, n)
        comp_loaded = bool(loaded[at].any())
        V = rigid_modes(tissue.positions[at], planar)  # (m, b, k)
        mask = free[at] & ~pins[at]  # (m, b)
        mask[:, :p] &= ~anchored[at, None]  # anchors hold translations
        hard = _unloaded_rotations(V, forces[at], p) if comp_loaded else V
        chosen, modes = _pin_modes(hard, mask)
        if modes is not None:
            where = f"connected component {comp} (particles {members[:5].tolist()}{'...' if len(members) > 5 else ''})"
            _check_balanced(modes, load[at].reshape(-1), scale, where)
        rows, cols = np.divmod(chosen, b)
        pins[members[rows], cols] = True
        if comp_loaded:
            mask[rows, cols] = False
            chosen, modes = _pin_modes(V, mask)
            if len(chosen):
                axes = np.array([[0.0], [0.0], [1.0]]) if planar else _rotation_axes(modes, V, mask, p)
                soft.append(SoftRotation(members, members[chosen // b] * b + chosen % b, axes))
    return pins, soft


def gauge_motions(tissue, loads, planar: bool) -> list[tuple[np.ndarray, np.ndarray]]:
    """The rigid motions of each connected component that are zero modes of ``Pi``.

    A component's rigid motion (translation ``t``, rotation ``omega`` about its
    centroid) is a zero mode when the constraints allow it (no anchor, no fixed
    translation or rotation it would move) and the loads do no work along it
    to any order: every translation of a balanced component, and the
    rotations about axes parallel to every external force (all rotations of
    an unloaded component). Rotations the loads stiffen (or destabilise) are
    not: their amount is part of the equilibrium.

    Parameters
    ----------
    tissue : Tissue
        The state (links decide the components; positions the centroids).
    loads : Loads or None
        Forces, torques, anchors and constraints.
    planar : bool
        Rigid coordinates ``(t_x, t_y, omega_z)`` if True, else ``(t, omega)``.

    Returns
    -------
    list of (members, T)
        Particle indices of a component and an orthonormal basis ``T``
        (k, j) of its zero-mode motions in the coordinates of
        :func:`rigid_modes` (k = 3 planar, 6 otherwise); components without
        any are left out.
    """
    n = tissue.n_particles
    free = free_unknowns(loads, n, planar)
    b = free.shape[1]
    p = len(POSITION[b])
    floppy = _floppy_rotations(tissue, None, free, p)
    forces = np.zeros((n, 3)) if loads is None else loads.forces
    torques = np.zeros((n, 3)) if loads is None else loads.torques
    anchored = np.zeros(n, bool) if loads is None else loads.anchor_stiffness > 0
    out = []
    k = 3 if planar else 6
    for members in _components(tissue):
        at = rows_of(members, n)
        mask = free[at] & ~floppy[at]
        mask[:, :p] &= ~anchored[at, None]
        C = _zero_work(forces[at], torques[at], p, k)
        if not C.shape[1]:
            continue
        if mask.all():  # nothing holds the component: every zero-work motion is a zero mode
            out.append((members, C))
            continue
        V = rigid_modes(tissue.positions[at], planar)
        _, modes = _pin_modes(V, mask, C)
        if modes is None:
            continue
        coeff, *_ = np.linalg.lstsq((V * mask[:, :, None]).reshape(-1, V.shape[2]), modes, rcond=None)
        q, _ = np.linalg.qr(coeff)
        out.append((members, q))
    return out


def rows_of(members: np.ndarray, n: int) -> np.ndarray | slice:
    """``members`` as an index: a slice (views, not copies) when it is every one of the ``n`` particles."""
    return slice(None) if len(members) == n else members


def _components(tissue) -> list[np.ndarray]:
    """Particle indices of each connected component (by links)."""
    n_comp, label = tissue.components()
    if n_comp == 1:
        return [np.arange(tissue.n_particles)]
    order = np.argsort(label, kind="stable")
    bounds = np.searchsorted(label[order], np.arange(n_comp + 1))
    return [order[bounds[c]:bounds[c + 1]] for c in range(n_comp)]


def _zero_work(forces: np.ndarray, torques: np.ndarray, p: int, k: int) -> np.ndarray:
    """Rigid motions (columns, in :func:`rigid_modes` coordinates) along which the
    dead loads do no work: translations (balanced loads), and rotations about axes
    parallel to every force when nothing carries a torque."""
    C = np.zeros((k, p))
    C[:p, :p] = np.eye(p)
    if torques.any():
        return C
    if p == 2:  # planar: rotation about z works against any in-plane force
        return C if forces.any() else np.eye(k)
    f2 = np.einsum("ni,ni->n", forces, forces)
    gram = f2.sum() * np.eye(3) - forces.T @ forces
    w, vecs = np.linalg.eigh(gram)
    axes = vecs[:, w <= 1e-12 * max(f2.sum(), 1e-300)]
    R = np.zeros((k, axes.shape[1]))
    R[p:, :] = axes
    return np.concatenate([C, R], axis=1)


def _pin_modes(V: np.ndarray, mask: np.ndarray, C: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray | None]:
    """Rigid modes ``V`` (m, b, k) (combined as ``V C``, if given) compatible with ``mask``
    (free unknowns), and a well-conditioned set of unknowns (flat indices into (m, b)) whose
    pinning removes them (pivoted QR)."""
    fixed_rows = V[~mask] if C is None else V[~mask] @ C  # (n_fixed, k or j)
    basis = C  # None: every rigid mode of V
    if len(fixed_rows):
        w, vecs = np.linalg.eigh(fixed_rows.T @ fixed_rows)
        null = vecs[:, w <= 1e-12 * max(w.max(), 1.0)]
        if null.shape[1] == 0:
            return np.zeros(0, dtype=np.int64), None
        basis = null if C is None else C @ null
    masked = V * mask[:, :, None]
    if basis is None:
        modes = masked.reshape(-1, V.shape[2])
    else:
        modes = np.einsum("mbk,kj->mbj", masked, basis).reshape(-1, basis.shape[1])
    return _pivots(modes, modes.shape[1]), modes


def _pivots(modes: np.ndarray, k: int) -> np.ndarray:
    """The first ``k`` pivots of a QR factorisation with column pivoting of ``modes.T`` (M x k modes).

    Greedy Gram-Schmidt: each pivot is the unknown (row of ``modes``) whose
    part orthogonal to the rows already chosen is the largest (ties: the
    first), as in LAPACK's ``geqp3``; the squared norms of those parts are
    downdated by the new direction, ``O(M k)`` per pivot.
    """
    norms = np.einsum("mk,mk->m", modes, modes)
    floor = 1e-12 * float(norms.max(initial=0.0))
    basis = np.zeros((modes.shape[1], k))  # orthonormal directions of the rows chosen so far
    chosen = np.zeros(k, dtype=np.int64)
    for j in range(k):
        i = int(np.argmax(norms))
        if not norms[i] > floor:  # rank-deficient modes: the next unused rows, as geqp3 leaves them
            chosen[j:] = np.setdiff1d(np.arange(len(modes)), chosen[:j])[: k - j]
            break
        chosen[j] = i
        r = modes[i] - basis[:, :j] @ (basis[:, :j].T @ modes[i])
        basis[:, j] = r / np.linalg.norm(r)
        norms -= (modes @ basis[:, j]) ** 2
        norms[chosen[: j + 1]] = 0.0
    return chosen


def _rotation_axes(modes: np.ndarray, V: np.ndarray, mask: np.ndarray, p: int) -> np.ndarray:
    """Orthonormal rotation axes spanned by the remaining modes (3, k)."""
    coeff, *_ = np.linalg.lstsq((V * mask[:, :, None]).reshape(-1, V.shape[2]), modes, rcond=None)
    q, _ = np.linalg.qr(coeff[p:])
    return q


def rotation_stiffness(positions: np.ndarray, forces: np.ndarray, axes: np.ndarray) -> np.ndarray:
    """Stiffness (k, k) of rigid rotations about ``axes`` (3, k) due to forces ``F_i``.

    The curvature of ``-sum F_i . r_i`` along ``exp(a [w]x)`` about the
    centroid is ``w^T S w`` with ``S = sum (F.r) I - sym(r F^T)``; returns
    ``axes^T S axes``. With the internal gradient in place of ``F`` it is the
    stiffness the internal stresses give the same rotations.

    Parameters
    ----------
    positions : ndarray (N, 3)
        Particle positions.
    forces : ndarray (N, 3)
        Forces ``F_i`` (``F0``).
    axes : ndarray (3, k)
        Orthonormal rotation axes.

    Returns
    -------
    ndarray (k, k)
        Stiffness in ``F0 d0`` per rad^2.
    """
    r = positions - positions.mean(axis=0)
    C = np.einsum("ni,nj->ij", r, forces)
    S = np.trace(C) * np.eye(3) - 0.5 * (C + C.T)
    return axes.T @ S @ axes


def balancing_rotation(positions: np.ndarray, forces: np.ndarray, torques: np.ndarray, axes: np.ndarray,
                       max_iter: int = 50) -> np.ndarray | None:
    """The rigid rotation nearest to the identity under which dead loads balance in moment.

    A free body without internal stress carries dead forces ``F_i`` at
    ``r_i`` and torques ``M_i``; turned rigidly by ``Q = exp([w]x)`` about
    its centroid ``c`` their moment about ``axes`` is
    ``axes^T (sum (Q (r_i - c)) x F_i + sum M_i)``. Newton on the
    ``k`` rotation amounts (exact Jacobian, steps of at most 0.5 rad) from
    ``w = 0`` finds the balancing rotation next to the start: under
    compression the unstable one (the equilibrium connected to the start),
    not the turned-around one a descent on ``Pi`` would reach.

    Parameters
    ----------
    positions : ndarray (m, 3)
        The body's particle positions.
    forces, torques : ndarray (m, 3)
        Dead forces and torques on them (``F0``, ``F0 d0``).
    axes : ndarray (3, k)
        Orthonormal axes of the rotations that are free.
    max_iter : int, default 50
        Most Newton steps.

    Returns
    -------
    ndarray (3,) or None
        The rotation vector ``w`` (rad, lab frame), or None if Newton did
        not balance the moment.
    """
    r = positions - positions.mean(axis=0)
    total_torque = torques.sum(axis=0)
    scale = max(float(np.abs(np.cross(r, forces)).sum() + np.abs(torques).sum()), 1e-300)
    a = np.zeros(axes.shape[1])
    for _ in range(max_iter):
        q = r @ expmap(axes @ a).T
        moment = axes.T @ (np.cross(q, forces).sum(axis=0) + total_torque)
        if np.abs(moment).max() <= 1e-13 * scale:
            return axes @ a
        J = np.stack([axes.T @ np.cross(np.cross(e, q), forces).sum(axis=0) for e in axes.T], axis=1)
        try:
            da = -np.linalg.solve(J, moment)
        except np.linalg.LinAlgError:
            return None
        norm = float(np.linalg.norm(da))
        a += da * min(1.0, 0.5 / max(norm, 1e-300))
    return None


def _unloaded_rotations(V: np.ndarray, forces: np.ndarray, p: int) -> np.ndarray:
    """Keep the translations and the rotations along which dead forces do no work.

    A rigid rotation about an axis ``w`` moves every particle perpendicular to
    ``w``; it does no work against the dead forces, to any order, exactly when
    every force is parallel to ``w`` (``F_i x w = 0``). Those rotations stay
    zero modes (e.g. rotation about the pull axis of a sheet under uniaxial
    tension in 3D); any other rotation is stiffened (or destabilised) by the
    loads and is left to the solver.
    """
    if p == 2:  # planar: the only rotation is about z, and in-plane forces work against it
        return V[:, :, :p] if forces.any() else V
    f2 = np.einsum("ni,ni->n", forces, forces)
    gram = f2.sum() * np.eye(3) - forces.T @ forces
    w, vecs = np.linalg.eigh(gram)
    free_rot = vecs[:, w <= 1e-12 * max(f2.sum(), 1e-300)]
    return np.concatenate([V[:, :, :p], V[:, :, p:] @ free_rot], axis=2)


def _floppy_rotations(tissue, loads, free, p) -> np.ndarray:
    """Pin the rotations of particles whose links have k1 = k2 = 0 (or that
    have no links): nothing resists them, and nothing but an external torque
    acts on them."""
    n = tissue.n_particles
    stiff = np.bincount(tissue.links.ravel(), np.repeat(tissue.k1 + tissue.k2, 2), n)
    pins = np.zeros_like(free)
    floppy = stiff == 0
    if not floppy.any():
        return pins
    if loads is not None:
        rot_axes = ROTATION[free.shape[1]]
        torque = np.abs(loads.torques[:, rot_axes]) * free[:, p:]
        bad = floppy & torque.any(axis=1)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise NoEquilibriumError(
                f"no equilibrium: particle {i} carries an external torque but nothing resists its "
                "rotation (no links with k1 or k2 > 0); lock its rotation or remove the torque"
            )
    pins[floppy, p:] = free[floppy, p:]
    return pins


def _check_balanced(modes: np.ndarray, load: np.ndarray, scale: float, where: str) -> None:
    work = modes.T @ load
    if np.abs(work).max() > 1e-10 * scale:
        raise NoEquilibriumError(
            f"no equilibrium: {where} is free to move but carries a net external "
            f"force/torque {np.abs(work).max():.3g} along a free rigid-body mode; anchor or fix it, "
            "or balance the loads"
        )
