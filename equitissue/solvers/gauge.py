"""The rigid-body gauge of parts free to move.

The equilibrium of a connected component without anchors or fixed
translations is defined only up to a rigid motion: Newton pins its zero
modes somewhere, so successive equilibria of a free sheet would drift by a
random walk. :func:`remove_rigid_motion` puts a new equilibrium in the gauge
of the paper's overdamped relaxation (eqs ``relaxF``, ``relaxM``), under
which internal forces move neither the centroid nor, to first order, the
orientation: ``sum dr = 0`` and ``sum (r - rbar) x dr + sum dtheta = 0``. The
plasticity layer applies it after every step
(``PlasticityParams.remove_rigid_motion``). Design notes: ``docs/design.md``.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from ..loads import Loads
from ..mechanics.geometry import expmap
from ..tissue import Tissue

__all__ = ["remove_rigid_motion"]


def remove_rigid_motion(before: Tissue, after: Tissue, loads: Loads) -> Tissue:
    """``after`` with the rigid part of its displacement from ``before`` removed.

    Applied on every connected component free to move (module docstring).

    A component with an anchor or a fixed translation is left alone; one
    carrying external forces or torques loses its mean translation only
    (its rotations are stiffened by the loads); an unloaded one also loses
    the rotation ``omega`` solving ``sum (r - rbar) x dr + sum dtheta =
    (sum |rho|^2 I - rho rho^T + n I) omega`` (``rho = r - rbar``), applied as
    an exact rigid rotation about the centroid. Rigid motions keep a free
    component in equilibrium, so the result is the same equilibrium.

    Parameters
    ----------
    before : Tissue
        The previous equilibrium (same particles).
    after : Tissue
        The new equilibrium (not modified); its links define the components.
    loads : Loads
        Anchors and fixed translations hold a component; forces, torques and
        locked rotations keep its rotation.

    Returns
    -------
    Tissue
        A copy of ``after`` in the gauge of the overdamped relaxation
        (positions in cell sizes).
    """
    n = after.n_particles
    graph = coo_matrix((np.ones(after.n_links), (after.links[:, 0], after.links[:, 1])), shape=(n, n))
    n_comp, label = connected_components(graph, directed=False)
    held = (loads.anchor_stiffness > 0) | ~loads.free_translation.all(axis=1)
    loaded = np.any(loads.forces != 0, axis=1) | np.any(loads.torques != 0, axis=1)
    locked = ~loads.free_rotation.all(axis=1)
    comp_held = np.bincount(label, held, n_comp) > 0
    comp_loaded = np.bincount(label, loaded | locked, n_comp) > 0
    out = after.copy()
    planar = np.ptp(after.positions[:, 2]) == 0.0 and np.ptp(before.positions[:, 2]) == 0.0
    for c in np.flatnonzero(~comp_held):
        idx = np.flatnonzero(label == c)
        dr = after.positions[idx] - before.positions[idx]
        shift = dr.mean(axis=0)
        pos = after.positions[idx] - shift
        if not comp_loaded[c] and len(idx) > 1:
            centre = pos.mean(axis=0)
            rho = pos - centre
            dtheta = _rotation_vectors(after.orientations[idx] @ np.swapaxes(before.orientations[idx], 1, 2))
            moment = np.cross(rho, dr - shift).sum(axis=0) + dtheta.sum(axis=0)
            inertia = (np.einsum("ij,ij->", rho, rho) + len(idx)) * np.eye(3) - rho.T @ rho
            omega = np.linalg.solve(inertia, moment)
            if planar:
                omega[:2] = 0.0
            undo = expmap(-omega)
            pos = centre + rho @ undo.T
            out.orientations[idx] = undo @ after.orientations[idx]
        out.positions[idx] = pos
    return out


def _rotation_vectors(R: np.ndarray) -> np.ndarray:
    """Rotation vectors of (near-identity) rotation matrices (K, 3, 3), first order."""
    return 0.5 * np.stack([R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]], axis=1)
