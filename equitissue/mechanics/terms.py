"""Per-link energy, gradient and Hessian, composed from the generated kernels.

The link energy of ``docs/design.md`` (its gradient is minus the paper's forces,
eqs ``MA``, ``MB``, ``Fpara``, ``torq_balance``) is the sum of three small
terms, each a generated kernel (:mod:`equitissue.kernels`):

    E_l = k1 (2 - t_A.u + t_B.u)   (bend,    eq Mbend)
        + k2 (1 - n_A.n_B)         (twist,   eq Mtorque)
        + k3/2 (d - ell)^2         (stretch, eq Fpara)

Local variables of a link are ``(d, theta_A, theta_B)`` with ``d = r_B - r_A``:
9 in space, 4 in the plane (``d_x, d_y, theta_Az, theta_Bz``). Terms that a
scene does not need are skipped: twist when every ``k2`` is 0 and always in a
planar scene (there ``n = +-e_z`` and ``n_A . n_B`` is constant).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .geometry import planar_link_vectors
from .law import TERMS

__all__ = ["LinkTerms", "link_terms", "project_psd"]


@dataclass
class LinkTerms:
    """Energy (L,), gradient (L, m) and Hessian (L, m, m) of every link in its
    local variables ``(d, theta_A, theta_B)``; ``g``/``H`` are None when not requested."""

    energy: np.ndarray
    g: np.ndarray | None
    H: np.ndarray | None


def link_terms(tissue, *, planar: bool, twist: bool = True, order: int = 2) -> LinkTerms:
    """Evaluate the link energy and, for ``order`` >= 1 and 2, its gradient and Hessian.

    Parameters
    ----------
    tissue : Tissue
    planar : bool
        Use the planar kernels (unknowns x, y, theta_z); the caller guarantees
        the state is planar (:func:`equitissue.newton.is_planar`).
    twist : bool
        Include the optional terms (twist; :func:`~equitissue.mechanics.law.optional_terms_needed`);
        ignored for terms constant in the plane when ``planar``.
    order : {0, 1, 2}
        0: energy only (line search); 1: energy and gradient; 2: all three.
    """
    from . import kernels

    suffix = ("e", "eg", "egh")[order]
    if planar:
        d, tA, tB = planar_link_vectors(tissue)
        vectors, K = {"d": d, "tA": tA, "tB": tB}, kernels.planar
    else:
        d, tA, tB, nA, nB = tissue.link_vectors()
        vectors, K = {"d": d, "tA": tA, "tB": tB, "nA": nA, "nB": nB}, kernels.spatial
    parts = []
    for term in TERMS:
        where = term.planar if planar else term.spatial
        if where is None or (term.optional and not twist):
            continue
        args = [vectors[k] if k in vectors else getattr(tissue, k) for k in term.inputs]
        parts.append((getattr(K, f"{term.name}_{suffix}")(*args, getattr(tissue, term.parameter)), where))
    if order == 0:
        return LinkTerms(sum(p for p, _ in parts), None, None)
    energy = sum(p[0] for p, _ in parts)
    g = parts[0][0][1]
    for p, s in parts[1:]:
        g[:, s] += p[1]
    H = None
    if order == 2:
        H = parts[0][0][2]
        for p, s in parts[1:]:
            H[:, s, s] += p[2]
    return LinkTerms(energy, g, H)


def project_psd(H: np.ndarray, floor: float = 0.0) -> np.ndarray:
    """Project each symmetric local Hessian onto the positive semidefinite cone
    (negative eigenvalues replaced by ``floor``): the guaranteed-descent
    fallback of the Newton solver where links are compressed or buckle.

    Parameters
    ----------
    H : ndarray (L, m, m)
        Symmetric local link Hessians.
    floor : float, default 0
        Value that replaces negative eigenvalues.

    Returns
    -------
    ndarray (L, m, m)
        The projected Hessians (``H`` itself if none had a negative eigenvalue).
    """
    w, V = np.linalg.eigh(H)
    if (w >= floor).all():
        return H
    w = np.maximum(w, floor)
    return np.einsum("lij,lj,lkj->lik", V, w, V)
