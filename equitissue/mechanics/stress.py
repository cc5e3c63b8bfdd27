"""Stress carried by each cell: the virial of its links' forces.

A link ``l`` between particles A and B with ``d = r_B - r_A`` and force
``F_A`` on end A (eqs ``Fpara``, ``torq_balance``; ``F_B = -F_A``) contributes
``w_l = 1/2 sym(d (x) F_A)`` to the stress of each of its two cells (the link
is shared: half to each end). Summed over a cell's links this is the virial
``S_i = sum_l w_l`` (Irving-Kirkwood, without the division by the cell's
volume, so its unit is ``F0 d0`` and it is the cell's stress times its volume
``~ d0^3``). Tension is positive: a stretched link (``|d| > ell``) gives
``w_l = 1/2 |d| k3 (|d| - ell) u u^T``.

The cell's plane is the one normal to its body z axis ``R_i e_z`` (the sheet
normal of a planar sheet, whose orientations are rotations about z);
:func:`cell_tension` is the mean normal stress in that plane.
"""

from __future__ import annotations

import numpy as np

from .paper_form import link_forces

__all__ = ["cell_normals", "cell_stress", "cell_tension", "plane_basis"]


def cell_normals(tissue) -> np.ndarray:
    """Each cell's normal, its body z axis in the lab frame ``R_i e_z`` (N, 3).

    Parameters
    ----------
    tissue : Tissue
        The state.

    Returns
    -------
    ndarray (N, 3)
        Unit normals (``e_z`` for every cell of a planar sheet).
    """
    return np.array(tissue.orientations[:, :, 2])


def plane_basis(normals: np.ndarray) -> np.ndarray:
    """Two orthonormal vectors spanning the plane normal to each of ``normals``.

    Parameters
    ----------
    normals : ndarray (K, 3)
        Unit vectors.

    Returns
    -------
    ndarray (K, 3, 2)
        Columns ``e1``, ``e2`` with ``e1 x e2 = n``; for ``n = e_z`` they are
        ``e_x``, ``e_y``.
    """
    n = np.asarray(normals, dtype=float).reshape(-1, 3)
    helper = np.where(np.abs(n[:, :1]) > 0.9, [[0.0, 1.0, 0.0]], [[1.0, 0.0, 0.0]])
    e1 = helper - np.einsum("ki,ki->k", helper, n)[:, None] * n
    e1 /= np.linalg.norm(e1, axis=1)[:, None]
    e2 = np.cross(n, e1)
    return np.stack([e1, e2], axis=2)


def cell_stress(tissue, cells=None) -> np.ndarray:
    """The virial stress of each cell, ``S_i = 1/2 sum_l sym(d_l (x) F_A,l)`` (module docstring).

    Parameters
    ----------
    tissue : Tissue
        The state (an equilibrium, for the stress to mean what it says).
    cells : array_like of int, optional
        The cells wanted; default every particle.

    Returns
    -------
    ndarray (K, 3, 3)
        Symmetric, tension positive, in ``F0 d0`` (zero for a cell without
        links or with stress-free links only).
    """
    n = tissue.n_particles
    idx = np.arange(n) if cells is None else np.asarray(cells, dtype=np.int64).reshape(-1)
    links = tissue.links
    if cells is not None:
        mine = np.zeros(n, dtype=bool)
        mine[idx] = True
        links_used = np.flatnonzero(mine[links].any(axis=1))
    else:
        links_used = np.arange(tissue.n_links)
    out = np.zeros((n, 3, 3))
    if len(links_used):
        sub = tissue if cells is None else _link_subset(tissue, links_used)
        F_A = link_forces(sub)[0]
        a, b = links[links_used, 0], links[links_used, 1]
        d = tissue.positions[b] - tissue.positions[a]
        w = 0.5 * np.einsum("li,lj->lij", d, F_A)
        w = 0.5 * (w + np.swapaxes(w, 1, 2))
        np.add.at(out, a, w)
        np.add.at(out, b, w)
    return out[idx]


def cell_tension(tissue, cells=None) -> np.ndarray:
    """Mean normal stress of each cell in its plane, ``p_i = (tr S_i - n_i.S_i n_i) / 2``.

    Parameters
    ----------
    tissue : Tissue
        The state.
    cells : array_like of int, optional
        The cells wanted; default every particle.

    Returns
    -------
    ndarray (K,)
        ``F0 d0``; positive for a stretched cell, negative for a compressed
        one (for a planar sheet: half the trace of :func:`cell_stress`).
    """
    S = cell_stress(tissue, cells)
    idx = slice(None) if cells is None else np.asarray(cells, dtype=np.int64).reshape(-1)
    n = cell_normals(tissue)[idx]
    return 0.5 * (np.trace(S, axis1=1, axis2=2) - np.einsum("ki,kij,kj->k", n, S, n))


def _link_subset(tissue, links: np.ndarray):
    """A shallow view of ``tissue`` with only ``links`` (for their forces)."""
    sub = object.__new__(type(tissue))
    sub.__dict__.update(tissue.__dict__)
    for name in (*tissue.LINK_GEOMETRY, *tissue.LINK_PARAMETERS):
        sub.__dict__[name] = getattr(tissue, name)[links]
    return sub
