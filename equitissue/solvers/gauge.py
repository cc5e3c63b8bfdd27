"""The rigid-motion gauge: an equilibrium carries no arbitrary rigid motion.

A connected component that is free to move has rigid motions along which
``Pi`` does not change at all: every translation (its loads are balanced, or
there is no equilibrium), and the rotations about axes parallel to every
external force (all rotations when it is unloaded). Newton pins such modes
somewhere, the overdamped RK4 relaxation drifts along none of them; the
equilibrium is only defined up to them (:func:`~.dofs.gauge_motions`).
:func:`remove_rigid_motion` fixes the gauge: the displacement of each such
component from the start is made orthogonal to its zero-mode rigid motions
(zero net translation and rotation, least squares over the particles'
translations and rotations), applied as an exact rigid motion, so the state
stays the same equilibrium. Rotations the loads stiffen are not gauge
freedoms: how far a loaded sample turns is part of its equilibrium.
"""

from __future__ import annotations

import numpy as np

from ..mechanics.geometry import expmap
from . import dofs
from .assembly import POSITION, ROTATION

__all__ = ["remove_rigid_motion", "rotation_vectors"]


def rotation_vectors(R: np.ndarray) -> np.ndarray:
    """Rotation vectors ``theta`` with ``exp([theta]x) = R`` (logarithm map), (K, 3, 3) -> (K, 3).

    Parameters
    ----------
    R : ndarray (K, 3, 3)
        Rotation matrices (angles below pi).

    Returns
    -------
    ndarray (K, 3)
        Axis times angle, in radians.
    """
    axial = 0.5 * np.stack([R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]], axis=1)
    s = np.linalg.norm(axial, axis=1)
    c = np.clip(0.5 * (np.trace(R, axis1=1, axis2=2) - 1.0), -1.0, 1.0)
    angle = np.arctan2(s, c)
    scale = np.where(s > 1e-12, angle / np.where(s > 1e-12, s, 1.0), 1.0)
    return axial * scale[:, None]


def _displacement(start, state, members: np.ndarray | slice, planar: bool) -> np.ndarray:
    """Per-particle blocks ``(dr, dtheta)`` of ``state`` from ``start`` on ``members``, flattened.

    Planar orientations are rotations about z: the turn is read from the 2 x 2
    blocks (``atan2`` of the relative rotation's antisymmetric and symmetric
    parts) instead of the logarithm of the whole 3 x 3 product.
    """
    b = 3 if planar else 6
    if planar:
        S, R = state.orientations[members, :2, :2], start.orientations[members, :2, :2]
        # S R^T on the plane: sin of the turn from its antisymmetric part, cos from its trace
        sin = S[:, 1, 0] * R[:, 0, 0] + S[:, 1, 1] * R[:, 0, 1] - S[:, 0, 0] * R[:, 1, 0] - S[:, 0, 1] * R[:, 1, 1]
        cos = S[:, 0, 0] * R[:, 0, 0] + S[:, 0, 1] * R[:, 0, 1] + S[:, 1, 0] * R[:, 1, 0] + S[:, 1, 1] * R[:, 1, 1]
        dth = np.arctan2(sin, cos)
        dr = state.positions[members, :2] - start.positions[members, :2]
        return np.concatenate([dr, dth[:, None]], axis=1).ravel()
    dr = state.positions[members] - start.positions[members]
    dth = rotation_vectors(state.orientations[members] @ np.swapaxes(start.orientations[members], 1, 2))
    return np.concatenate([dr[:, POSITION[b]], dth[:, ROTATION[b]]], axis=1).ravel()


def remove_rigid_motion(start, state, loads=None, *, planar: bool | None = None, sweeps: int = 10):
    """``state`` with its zero-mode rigid motion relative to ``start`` removed.

    Parameters
    ----------
    start : Tissue
        The reference state (e.g. the tissue a solve started from).
    state : Tissue
        The state to gauge (same particles and links; not modified).
    loads : Loads, optional
        Decide which rigid motions are zero modes (:func:`~.dofs.gauge_motions`).
    planar : bool, optional
        Use the planar rigid motions ``(t_x, t_y, omega_z)``; default: planar
        when both states and the loads are.
    sweeps : int, default 10
        Most least-squares corrections applied in turn (each is applied as an
        exact rigid motion, so what remains is second order in the last one);
        they stop once the correction is at rounding level.

    Returns
    -------
    Tissue
        A copy of ``state``; on every component free to move, its
        displacement from ``start`` has no component along that component's
        zero-mode rigid motions (positions in cell sizes).
    """
    if planar is None:
        planar = dofs.is_planar(start, loads) and dofs.is_planar(state, loads)
    b = 3 if planar else 6
    p = len(POSITION[b])
    out = state.copy()
    for members, T in dofs.gauge_motions(start, loads, planar):
        if len(members) == start.n_particles:  # the whole tissue: views instead of copies
            members = slice(None)
        centre = start.positions[members].mean(axis=0)
        A = dofs.rigid_modes(start.positions[members], planar, centre).reshape(-1, T.shape[0]) @ T
        normal = A.T @ A  # least squares by its normal equations: A has a few well-scaled columns
        extent = 1.0 + float(np.abs(start.positions[members] - centre).max())
        for _ in range(sweeps):
            coef = np.linalg.solve(normal, A.T @ _displacement(start, out, members, planar))
            beta = T @ coef
            t, omega = np.zeros(3), np.zeros(3)
            t[POSITION[b]] = beta[:p]
            omega[ROTATION[b]] = beta[p:]
            if np.abs(t).max() + np.abs(omega).max() * extent <= 1e-15 * extent:
                break
            Q = expmap(omega)
            # the motion X -> c + t + Q (X - c) is undone by x -> c + Q^T (x - c - t)
            out.positions[members] = centre + (out.positions[members] - centre - t) @ Q
            out.orientations[members] = Q.T @ out.orientations[members]
    return out
