"""Rotations and link frames (paper eqs ``rot1``, ``rot2``).

Orientations are rotation matrices, body to lab. Infinitesimal rotations are
spatial rotation vectors ``theta`` applied as ``R <- exp([theta]x) R``.
"""

from __future__ import annotations

import numpy as np

__all__ = ["cross", "expmap", "hat", "link_normal", "planar_link_vectors", "rotate", "rotation_error", "unit"]


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross products ``a x b`` of (..., 3) arrays (broadcast).

    The same products and differences as :func:`numpy.cross`, so the same
    bits, without its axis handling: that costs more than the arithmetic on
    the small arrays of a time step.

    Parameters
    ----------
    a, b : ndarray (..., 3)
        The factors, broadcast against each other.

    Returns
    -------
    ndarray (..., 3)
        ``a x b``.
    """
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    np.subtract(a1 * b2, a2 * b1, out=out[..., 0])
    np.subtract(a2 * b0, a0 * b2, out=out[..., 1])
    np.subtract(a0 * b1, a1 * b0, out=out[..., 2])
    return out


def hat(v: np.ndarray) -> np.ndarray:
    """Cross-product matrices ``[v]x`` of vectors ``v`` (..., 3) -> (..., 3, 3)."""
    v = np.asarray(v, dtype=float)
    x, y, w = v[..., 0], v[..., 1], v[..., 2]
    K = np.zeros(v.shape[:-1] + (3, 3))
    K[..., 0, 1], K[..., 0, 2] = -w, y
    K[..., 1, 0], K[..., 1, 2] = w, -x
    K[..., 2, 0], K[..., 2, 1] = -y, x
    return K


def _rodrigues(theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``sin|t| / |t|`` and ``(1 - cos|t|) / |t|^2`` per rotation vector (series below 1e-4 rad)."""
    angle = np.linalg.norm(theta, axis=-1)
    small = angle < 1e-4
    a2 = angle * angle
    safe = np.where(small, 1.0, angle)
    s = np.where(small, 1.0 - a2 / 6.0 + a2 * a2 / 120.0, np.sin(safe) / safe)
    c = np.where(small, 0.5 - a2 / 24.0 + a2 * a2 / 720.0, (1.0 - np.cos(safe)) / (safe * safe))
    return s, c


def expmap(theta: np.ndarray) -> np.ndarray:
    """Rotation matrices ``exp([theta]x)`` by Rodrigues' formula, (..., 3) -> (..., 3, 3).

    Accurate for all angles, including angles beyond pi and near zero
    (series expansion below 1e-4 rad).
    """
    theta = np.asarray(theta, dtype=float)
    s, c = _rodrigues(theta)
    K = hat(theta)
    eye = np.broadcast_to(np.eye(3), K.shape)
    return eye + s[..., None, None] * K + c[..., None, None] * (K @ K)


def rotate(theta: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``exp([theta]x) v`` row by row, without forming the matrices (:func:`expmap`'s coefficients).

    Parameters
    ----------
    theta : ndarray (..., 3)
        Rotation vectors (axis times angle, rad).
    v : ndarray (..., 3)
        Vectors to turn.

    Returns
    -------
    ndarray (..., 3)
    """
    theta = np.asarray(theta, dtype=float)
    s, c = _rodrigues(theta)
    tv = cross(theta, v)
    return v + s[..., None] * tv + c[..., None] * cross(theta, tv)


def rotation_error(R: np.ndarray) -> np.ndarray:
    """Distance of each matrix from SO(3): ``max |R^T R - I|`` per matrix, or
    ``inf`` where the determinant is not positive."""
    R = np.asarray(R, dtype=float)
    err = np.abs(np.swapaxes(R, -1, -2) @ R - np.eye(3)).max(axis=(-1, -2))
    return np.where(np.linalg.det(R) > 0, err, np.inf)


def unit(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit vectors and norms of ``v`` (..., 3)."""
    norm = np.linalg.norm(v, axis=-1)
    return v / np.where(norm > 0, norm, 1.0)[..., None], norm


def link_normal(u: np.ndarray, rule: str = "sheet") -> np.ndarray:
    """A unit normal perpendicular to each link direction ``u`` (L, 3).

    Parameters
    ----------
    u : ndarray (L, 3)
        Unit link directions.
    rule : {"sheet", "reference"}
        ``"sheet"`` (default): the part of ``e_z`` perpendicular to ``u``, so a
        planar sheet in the z = 0 plane gets ``n = e_z`` and, as the paper
        states for planar deformations, its links never twist. ``"reference"``:
        ``normalise(u x e_z)`` as in the authors' reference code (in-plane for a
        planar sheet, so twist then couples to in-plane bending). Either rule
        falls back to ``e_x`` when ``u`` is (nearly) parallel to ``e_z``.
    """
    u = np.asarray(u, dtype=float)
    ez = np.array([0.0, 0.0, 1.0])
    ex = np.array([1.0, 0.0, 0.0])
    if rule == "sheet":
        n = ez - u[:, 2:3] * u
        alt = ex - u[:, 0:1] * u
    elif rule == "reference":
        n = np.cross(u, ez)
        alt = np.cross(u, ex)
    else:
        raise ValueError(f"normal rule must be 'sheet' or 'reference', not {rule!r}")
    parallel = np.linalg.norm(n, axis=1) < 1e-6
    n[parallel] = alt[parallel]
    return unit(n)[0]


def planar_link_vectors(tissue) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """In-plane ``d``, ``t_A``, ``t_B`` of the links of a planar tissue (eqs ``rot1``, ``rot2``).

    The body-frame ``t0`` is turned by each particle's angle about z (read
    from its orientation's first column): cheaper than the 3 x 3 products of
    :meth:`~equitissue.Tissue.link_vectors`, exact for rotations about z.

    Parameters
    ----------
    tissue : Tissue
        A planar tissue (orientations rotations about z, ``t0`` in the plane).

    Returns
    -------
    d, tA, tB : ndarray (L, 2)
        Link vectors ``r_B - r_A`` (cell sizes) and the lab-frame preferred
        directions at ends A and B.
    """
    a, b = tissue.links[:, 0], tissue.links[:, 1]
    xy = tissue.positions[:, :2]
    d = np.take(xy, b, axis=0)  # row gathers: about half the time of pos[b, :2]
    d -= np.take(xy, a, axis=0)
    cos_sin = tissue.orientations[:, :2, 0]
    t0 = tissue.t0

    def turn(i, v):
        cs = np.take(cos_sin, i, axis=0)
        c, s, out = cs[:, 0], cs[:, 1], np.empty((len(i), 2))
        np.subtract(c * v[:, 0], s * v[:, 1], out=out[:, 0])
        np.add(s * v[:, 0], c * v[:, 1], out=out[:, 1])
        return out

    return d, turn(a, t0[:, 0]), turn(b, t0[:, 1])
