"""The link law, declared once: its energy terms and the parameters they read.

Each term of the link energy (``docs/design.md`` section 1; its gradient is
minus the paper's forces and torques) is a generated kernel family
``<name>_e``, ``<name>_eg``, ``<name>_egh`` in :mod:`.kernels` and one
:class:`Term` here. Everything else reads this table: the composition per
link (:func:`equitissue.mechanics.terms.link_terms`), the per-link fields
of :class:`equitissue.Tissue` (and so its save format and checkpoints), the
kept factorisations' test for changed links, and the parameter sensitivities
of :mod:`equitissue.analysis`. A new law is its derivation
(``derivations/``), a kernel regeneration (``python -m derivations``) and one
entry in :data:`TERMS`. (The hand-written paper-form forces,
:mod:`equitissue.mechanics.paper_form`, are the independent check of the
paper's three terms and would need the new term written out by hand too.)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["LINK_PARAMETERS", "STIFFNESSES", "TERMS", "Term", "optional_terms_needed"]


@dataclass(frozen=True)
class Term:
    """One term of the link energy.

    Attributes
    ----------
    name : str
        Kernel family name in :mod:`equitissue.mechanics.kernels`.
    parameter : str
        The per-link stiffness it is proportional to (a :class:`~equitissue.Tissue` field).
    label : str
        The paper's equation label.
    inputs : tuple of str
        Link quantities the kernel takes before the stiffness: ``d`` (link
        vector), ``tA``, ``tB``, ``nA``, ``nB`` (lab-frame directions and
        normals), or a Tissue link field (``rest_length``).
    spatial, planar : slice or None
        The local variables it depends on, in the 9 spatial ``(d, theta_A,
        theta_B)`` and the 4 planar ``(d_x, d_y, theta_Az, theta_Bz)``
        unknowns; ``planar=None``: constant in a planar scene (skipped).
    optional : bool
        Skipped where its parameter is zero on every link (the ``twist``
        argument of :func:`~equitissue.mechanics.terms.link_terms`, decided by
        :func:`optional_terms_needed`).
    """

    name: str
    parameter: str
    label: str
    inputs: tuple[str, ...]
    spatial: slice
    planar: slice | None
    optional: bool = False


#: The terms, in the order their contributions are summed (bend first: its
#: gradient and Hessian arrays cover all local variables).
TERMS: tuple[Term, ...] = (
    Term("bend", "k1", "Mbend", ("d", "tA", "tB"), slice(0, 9), slice(0, 4)),
    Term("stretch", "k3", "Fpara", ("d", "rest_length"), slice(0, 3), slice(0, 2)),
    Term("twist", "k2", "Mtorque", ("nA", "nB"), slice(3, 9), None, optional=True),
)

#: Per-link stiffness fields, in the paper's order (bend, twist, stretch).
STIFFNESSES: tuple[str, ...] = ("k1", "k2", "k3")
#: Every per-link parameter field of a Tissue: the stiffnesses and the Bell force scale.
LINK_PARAMETERS: tuple[str, ...] = (*STIFFNESSES, "f_star")



def optional_terms_needed(tissue) -> bool:
    """Whether any optional term (twist) has a nonzero parameter on some link.

    Parameters
    ----------
    tissue : Tissue
        Read for the per-link parameters of the optional terms.

    Returns
    -------
    bool
        False when every optional term can be skipped.
    """
    return any(bool(np.any(getattr(tissue, t.parameter) > 0)) for t in TERMS if t.optional)


assert sorted(STIFFNESSES) == sorted(t.parameter for t in TERMS)
