"""The stiffness matrix (Hessian of ``Pi``) of a state, assembled for users and analyses.

The solvers assemble it themselves through a kept layout
(:class:`~.assembly.DofLayout`); :func:`stiffness_matrix` is the one-shot
version for normal modes, sensitivities (:mod:`equitissue.analysis`),
stability checks and benchmarks.
"""

from __future__ import annotations

import numpy as np

from ..errors import require_tissue
from ..loads import Loads
from ..mechanics.law import optional_terms_needed
from ..mechanics.terms import link_terms
from . import dofs
from .assembly import DofLayout

__all__ = ["stiffness_matrix"]


def stiffness_matrix(tissue, loads: Loads | None = None, *, planar: bool | None = None,
                     triangle: str = "full", return_layout: bool = False):
    """The Hessian of ``Pi`` at the current state, assembled (CSC).

    Unknowns per particle: ``(x, y, theta_z)`` when planar (detected if
    ``planar`` is None), else ``(x, y, z, theta_x, theta_y, theta_z)``, in
    particle order, with the unknowns fixed by ``loads`` removed (no zero-mode
    pinning). Useful for normal modes and for benchmarking the linear solvers.

    Parameters
    ----------
    tissue : Tissue
        The state at which the Hessian is taken.
    loads : Loads, optional
        Constraints (remove unknowns), anchors (add ``k0`` to the
        translational diagonal, eq ``fix1``) and the rest-length factor
        (``Loads.rest_scale``); default none.
    planar : bool, optional
        Solve for ``(x, y, theta_z)`` only; default None detects a planar
        scene.
    triangle : {"full", "lower"}, default "full"
        Assemble the whole symmetric matrix or only its lower triangle
        (CHOLMOD reads only the lower triangle).
    return_layout : bool, default False
        Also return the :class:`~equitissue.solvers.assembly.DofLayout` the
        matrix was assembled with (maps particle blocks to unknowns).

    Returns
    -------
    K : scipy.sparse.csc_matrix
        Second derivatives of ``Pi``: force per length (units of ``k3``) in
        the translation block, ``F0 d0`` per radian in the rotation block.
    free : ndarray (N, b) of bool
        Which unknowns the rows and columns correspond to.
    layout : DofLayout
        Only with ``return_layout=True``.
    """
    require_tissue(tissue, "stiffness_matrix")
    loads = Loads(tissue) if loads is None else loads
    tissue = loads.applied_to(tissue)  # rest lengths times Loads.rest_scale, if set
    use_planar = dofs.is_planar(tissue, loads) if planar is None else planar
    free = dofs.free_unknowns(loads, tissue.n_particles, use_planar)
    layout = DofLayout(tissue.n_particles, tissue.links, use_planar, free, triangle)
    terms = link_terms(tissue, planar=use_planar, twist=optional_terms_needed(tissue), order=2)
    diag = None
    if loads.has_anchors:
        diag = np.zeros(free.shape)
        diag[:, : 2 if use_planar else 3] = loads.anchor_stiffness[:, None]
    K = layout.matrix(terms.H, diag)
    return (K, free, layout) if return_layout else (K, free)
