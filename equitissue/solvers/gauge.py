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

from ..errors import require_tissue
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

    Raises
    ------
    TypeError
        ``start`` or ``state`` is not a Tissue.
    ValueError
        ``state`` (or ``loads``) has another number of particles than ``start``.
    """
    _check_states(start, state, loads)
    if planar is None:
        planar = dofs.is_planar(start, loads) and dofs.is_planar(state, loads)
    out = state.copy()
    for members, T in dofs.gauge_motions(start, loads, planar):
        members = dofs.rows_of(members, start.n_particles)
        (_planar_sweeps if planar else _sweeps)(start, out, members, T, sweeps)
    return out


def _check_states(start, state, loads) -> None:
    """Both states tissues of the same particles, and the loads built for them."""
    for value in (start, state):
        require_tissue(value, "remove_rigid_motion")
    if state.n_particles != start.n_particles:
        raise ValueError(f"remove_rigid_motion: state has {state.n_particles} particles, start has "
                         f"{start.n_particles}: the gauge compares the same particles")
    if loads is not None and loads.n_particles != start.n_particles:
        raise ValueError(f"remove_rigid_motion: loads are built for {loads.n_particles} particles, start has "
                         f"{start.n_particles}")


class _Fit:
    """Least squares of a displacement on a component's zero-mode rigid motions ``A T``."""

    def __init__(self, start, members, T: np.ndarray, planar: bool) -> None:
        b = 3 if planar else 6
        self.T, self.pos, self.rot, self.p = T, POSITION[b], ROTATION[b], len(POSITION[b])
        self.centre = start.positions[members].mean(axis=0)
        self.A = dofs.rigid_modes(start.positions[members], planar, self.centre).reshape(-1, T.shape[0]) @ T
        self.normal = self.A.T @ self.A  # normal equations: A has a few well-scaled columns
        self.extent = 1.0 + float(np.abs(start.positions[members] - self.centre).max())

    def correction(self, d: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """The rigid motion ``(t, omega)`` that fits ``d`` (flattened blocks); None at rounding level."""
        beta = self.T @ np.linalg.solve(self.normal, self.A.T @ d)
        t, omega = np.zeros(3), np.zeros(3)
        t[self.pos] = beta[: self.p]
        omega[self.rot] = beta[self.p :]
        if np.abs(t).max() + np.abs(omega).max() * self.extent <= 1e-15 * self.extent:
            return None
        return t, omega


def _sweeps(start, out, members, T: np.ndarray, sweeps: int) -> None:
    """Undo the zero-mode rigid motion of ``out`` on ``members``, in place (six unknowns per particle)."""
    fit = _Fit(start, members, T, planar=False)
    c = fit.centre
    for _ in range(sweeps):
        motion = fit.correction(_displacement(start, out, members, False))
        if motion is None:
            return
        t, Q = motion[0], expmap(motion[1])
        # the motion X -> c + t + Q (X - c) is undone by x -> c + Q^T (x - c - t)
        out.positions[members] = c + (out.positions[members] - c - t) @ Q
        out.orientations[members] = Q.T @ out.orientations[members]


def _planar_sweeps(start, out, members, T: np.ndarray, sweeps: int) -> None:
    """As :func:`_sweeps` for planar states, turning the orientations once.

    The particles' turns from the start are read from the orientations once;
    each sweep's turn about z is then subtracted from them, and the
    orientations are turned at the end by the product of the sweeps' rotations.
    """
    fit = _Fit(start, members, T, planar=True)
    c = fit.centre
    d = _displacement(start, out, members, True).reshape(-1, 3)
    x, x0, turned = out.positions[members], start.positions[members, :2], None
    for _ in range(sweeps):
        motion = fit.correction(d.ravel())
        if motion is None:
            break
        t, Q = motion[0], expmap(motion[1])
        x = c + (x - c - t) @ Q
        turned = Q.T if turned is None else Q.T @ turned
        d = np.concatenate([x[:, :2] - x0, d[:, 2:] - motion[1][2]], axis=1)
    if turned is not None:
        out.positions[members] = x
        # a turn about z mixes the first two rows of each orientation and keeps the third
        first, second = out.orientations[members, 0, :], out.orientations[members, 1, :]
        out.orientations[members, 0, :], out.orientations[members, 1, :] = (
            turned[0, 0] * first + turned[0, 1] * second, turned[1, 0] * first + turned[1, 1] * second)
