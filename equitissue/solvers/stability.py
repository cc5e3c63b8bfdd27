"""Leaving a saddle of ``Pi``: a step along the stiffness matrix's lowest mode.

Newton stalls next to a saddle of the potential ``Pi`` (a compressed chain
about to buckle: the exact Hessian is indefinite, and the PSD-projected one
that Newton factorises hides the unstable direction). A step along the
eigenvector of the lowest, negative, eigenvalue of the stiffness matrix,
signed and sized to lower ``Pi``, puts the state on the downhill side, from
where Newton can make progress again. The plasticity layer tries it before continuation
when a re-equilibration after an event stalls
(:mod:`equitissue.plasticity.reequilibrate`). The step is deterministic
(Lanczos from a fixed start vector), so runs stay bit-reproducible. Design
notes: ``docs/design.md``.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.sparse.linalg import ArpackError, eigsh

from ..loads import Loads
from ..mechanics.geometry import expmap
from ..mechanics.paper_form import energy
from ..tissue import Tissue
from .equilibrate import stiffness_matrix

__all__ = ["negative_curvature_step"]

def negative_curvature_step(tissue: Tissue, loads: Loads | None, size: float = 0.1) -> Tissue | None:
    """Move off a saddle of ``Pi`` along the lowest-eigenvalue mode of the stiffness matrix.

    A step along the eigenvector of the lowest (negative) eigenvalue of the
    stiffness matrix, signed and sized (largest particle displacement
    ``size``, else ``size/3``, ``3 size``) to lower ``Pi``.

    Newton stalls next to a saddle (a compressed chain about to buckle: the
    exact Hessian is indefinite, the PSD-projected one hides the unstable
    direction). Deterministic (Lanczos from a fixed start vector). Returns the
    moved tissue, or None when the Hessian has no negative eigenvalue or no
    step lowers ``Pi``.

    Parameters
    ----------
    tissue : Tissue
        The stalled state (not modified).
    loads : Loads or None
        The loads (constraints remove unknowns; forces and anchors enter ``Pi``).
    size : float, default 0.1
        Largest particle displacement of the first trial step, in cell sizes.

    Returns
    -------
    Tissue or None
        The moved tissue with lower ``Pi``, or None.
    """
    mode = _lowest_mode(tissue, loads)
    if mode is None:
        return None
    dr, dth = mode
    unit = max(float(np.linalg.norm(dr, axis=1).max()), 1e-300)
    base = energy(tissue, loads)
    best, best_e = None, base
    for amp in (size, size / 3.0, 3.0 * size):
        for sign in (1.0, -1.0):
            a = sign * amp / unit
            trial = tissue.copy()
            trial.positions = tissue.positions + a * dr
            trial.orientations = expmap(a * dth) @ tissue.orientations
            e = energy(trial, loads)
            if e < best_e:
                best, best_e = trial, e
        if best is not None:
            return best
    return None


def _lowest_mode(tissue: Tissue, loads: Loads | None) -> tuple[np.ndarray, np.ndarray] | None:
    """Translations and rotations (N, 3) of the lowest mode, or None if it is not negative."""
    K, free = stiffness_matrix(tissue, loads)
    n = K.shape[0]
    if n < 2:
        return None
    try:
        lam, vec = eigsh(K, k=1, which="SA", v0=np.full(n, 1.0 / math.sqrt(n)), tol=1e-8,
                         maxiter=max(1000, 20 * n))
    except ArpackError:
        return None
    scale = float(np.abs(K.diagonal()).mean())
    if lam[0] >= -1e-9 * scale:
        return None
    b = free.shape[1]
    blocks = np.zeros(free.size)
    blocks[free.ravel()] = vec[:, 0]
    blocks = blocks.reshape(-1, b)
    pos, rot = (np.array([0, 1]), np.array([2])) if b == 3 else (np.arange(3), np.arange(3))
    dr = np.zeros((len(blocks), 3))
    dr[:, pos] = blocks[:, : len(pos)]
    dth = np.zeros((len(blocks), 3))
    dth[:, rot] = blocks[:, len(pos):]
    return dr, dth
