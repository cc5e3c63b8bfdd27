"""Reusing a stiffness factorisation across nearby solves (chord steps).

Between two events of a plasticity run the stiffness matrix ``K`` changes
by a few links (removed or inserted) and, slightly, everywhere (rest
lengths drift, eq ``linklength``; particles move). A Newton direction from
the last factorisation ``K_f``, corrected exactly for the changed links by
the Woodbury identity,

    (K_f + E D E^T)^-1 r = y - W (I + D E^T W)^-1 D E^T y,
    y = K_f^-1 r,   W = K_f^-1 E,

(``E``: unit columns of the unknowns the changed links touch; ``D``: the
change of their link Hessians, docs/design.md, eq. (H)), costs one multi-column
triangular solve instead of a numeric factorisation. It is a chord
(modified Newton) step: :func:`equitissue.newton.newton` takes it only
while it contracts the residual quickly and refactorises otherwise, so the
answer (and its residual check) is the same as plain Newton's.

:class:`FactorMemory` remembers what was factorised (the layout, the
clamped unknowns, the link set and the matrix values), so that the state
can be written to and restored from a checkpoint and a resumed run repeats
the same floating-point operations.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import scipy.sparse as sp

from ..mechanics.law import STIFFNESSES
from ..mechanics.terms import link_terms
from ..tissue import Tissue
from .assembly import DofLayout

__all__ = ["Chord", "FactorMemory"]

#: Link fields a factorisation depends on (with the particle state).
_LINK_FIELDS = Tissue.MECHANICAL_LINK_FIELDS


def _fields(tissue) -> dict[str, np.ndarray]:
    return {name: getattr(tissue, name) for name in _LINK_FIELDS}


class _Links:
    """Some links (from a dict of link arrays) at a given particle state:
    what :func:`equitissue.mechanics.terms.link_terms` reads of a tissue."""

    def __init__(self, fields: dict, select: np.ndarray, positions: np.ndarray, orientations: np.ndarray) -> None:
        for name in _LINK_FIELDS:
            setattr(self, name, fields[name][select])
        self.positions, self.orientations = positions, orientations

    def link_vectors(self):
        return Tissue.link_vectors(self)


def _block_diagonal(blocks: list[np.ndarray]) -> np.ndarray:
    """The block-diagonal matrix of square ``blocks`` (the Woodbury matrix ``C``).

    What ``scipy.linalg.block_diag`` gives, without its per-call overhead (``C`` is built at the
    start of every solve that uses the kept factorisation).

    Parameters
    ----------
    blocks : list of ndarray (m_i, m_i)
        Local Hessian changes of the changed links, docs/design.md, eq. (H).

    Returns
    -------
    ndarray (sum m_i, sum m_i)
        Zero outside the blocks.
    """
    sizes = [len(h) for h in blocks]
    out = np.zeros((sum(sizes), sum(sizes)))
    at = 0
    for h, m in zip(blocks, sizes, strict=True):
        out[at:at + m, at:at + m] = h
        at += m
    return out


def _slots(layout: DofLayout) -> np.ndarray:
    """Pattern index of each link the layout is bound to."""
    return np.arange(len(layout.pattern_links)) if layout.slot is None else layout.slot


class Chord:
    """Solves with a kept factorisation, optionally corrected for changed links.

    The correction is ``U C U^T`` with one block per changed link: ``U``'s
    columns map the link's local variables ``(d, theta_A, theta_B)`` to the
    free unknowns of its two particles (``d = r_B - r_A``), ``C`` is the
    change of its local Hessian (docs/design.md, eq. (H)); Woodbury:
    ``(K_f + U C U^T)^-1 r = y - W (I + C U^T W)^-1 C U^T y``, ``y = K_f^-1 r``,
    ``W = K_f^-1 U``.

    Parameters
    ----------
    solver :
        A direct linear solver holding the factorisation of ``K_f``.
    rows, coef : ndarray (q, 2b), optional
        ``U^T``: column ``k`` of ``U`` has ``coef[k, j]`` at free unknown
        ``rows[k, j]`` (-1: none).
    C : ndarray (q, q), optional
        Block-diagonal local Hessian change (force per length and its
        rotational counterparts).
    W : ndarray (n, q), optional
        ``K_f^-1 U``.
    """

    def __init__(self, solver, rows: np.ndarray | None = None, coef: np.ndarray | None = None,
                 C: np.ndarray | None = None, W: np.ndarray | None = None) -> None:
        self.solver, self.rows, self.coef, self.C, self.W = solver, rows, coef, C, W
        if W is not None:  # row index len(W) is the "no unknown" slot: read as zero
            self._none = self.rows >= len(W)
            self._at = np.where(self._none, 0, self.rows)
        self.S = None if W is None else np.eye(len(C)) + C @ self._project(W)

    def _project(self, x: np.ndarray) -> np.ndarray:
        """``U^T x`` for a vector (n,) or matrix (n, k).

        Only the ``q x 2b`` rows the links touch are read (no copy of ``x``):
        the "no unknown" slot contributes an exact zero, as a zero row would.
        """
        picked = x[self._at]  # (q, 2b) or (q, 2b, k)
        none = self._none.reshape(self._none.shape + (1,) * (x.ndim - 1))
        picked = np.where(none, 0.0, picked)
        return np.einsum("qj,qj...->q...", self.coef, picked)

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        """``(K_f + U C U^T)^-1 rhs``; raises ``numpy.linalg.LinAlgError`` if singular.

        Parameters
        ----------
        rhs : ndarray (n,)
            Right-hand side on the free unknowns (a gradient of ``Pi``:
            forces in ``F0``, torques in ``F0 d0``).

        Returns
        -------
        ndarray (n,)
            The corrected chord direction (translations in cell sizes,
            rotations in radians).

        Raises
        ------
        numpy.linalg.LinAlgError
            The Woodbury capacitance matrix ``I + C U^T W`` is singular.
        """
        y = np.asarray(self.solver.solve(rhs)).ravel()
        if self.W is None:
            return y
        return y - self.W @ np.linalg.solve(self.S, self.C @ self._project(y))


class FactorMemory:
    """What the workspace's linear solver last factorised.

    Parameters
    ----------
    max_links : int
        Most changed links a Woodbury correction handles; beyond it the
        kept factorisation is not used.
    """

    def __init__(self, max_links: int = 16) -> None:
        self.max_links = max_links
        self.clear()

    def clear(self) -> None:
        """Forget the kept factorisation and any restored state."""
        self.forget()
        self._pending = None

    def forget(self) -> None:
        """Forget the kept factorisation (it was replaced or failed)."""
        self.layout = None
        self.clamp = None
        self.links = None
        self.slot = None
        self.data = None
        self.shift = 0.0
        self._columns: dict[tuple[int, int], tuple[np.ndarray, np.ndarray, np.ndarray]] = {}

    @property
    def valid(self) -> bool:
        """True while a factorisation is kept."""
        return self.layout is not None

    def record(self, layout: DofLayout, clamp: np.ndarray, tissue, K: sp.csc_matrix, shift: float) -> None:
        """Note a factorisation of ``K`` (+ ``shift`` I) for ``tissue``'s links.

        Parameters
        ----------
        layout : DofLayout
            The layout ``K`` was assembled on.
        clamp : ndarray of int
            Free-unknown indices clamped (pinned) in that factorisation.
        tissue : Tissue
            The state whose links (fields ``links``, ``t0``, ``n0``,
            ``rest_length``, ``k1``, ``k2``, ``k3``) were factorised.
        K : scipy.sparse.csc_matrix
            The factorised matrix (its values are kept by reference, not
            copied: the solver never modifies a matrix after factorising it).
        shift : float
            Diagonal shift added before factorising (Levenberg-Marquardt
            damping; 0 for none), in the units of ``K``.
        """
        self.layout = layout
        self.clamp = np.asarray(clamp, dtype=np.int64).copy()
        self.links = _fields(tissue)
        self.slot = _slots(layout).copy()
        self.data = K.data
        self.shift = float(shift)
        self._columns = {}

    def _kept_for(self, layout: DofLayout, clamp: np.ndarray) -> bool:
        """True if the kept factorisation was made on ``layout`` with the clamps ``clamp``."""
        return layout is self.layout and np.array_equal(np.asarray(clamp, np.int64), self.clamp)

    def stale(self, layout: DofLayout, clamp: np.ndarray, tissue, solver) -> Chord | None:
        """The kept factorisation as it is, where :meth:`chord` refuses it for too many changed links.

        Not a Newton direction then, but still a symmetric positive definite
        approximation of the current Hessian: a preconditioner for
        conjugate gradients on the exact one (:meth:`Newton.stale_iteration
        <equitissue.solvers.newton.Newton.stale_iteration>`).

        Parameters
        ----------
        layout, clamp, tissue, solver :
            As :meth:`chord`.

        Returns
        -------
        Chord or None
            Solves with the kept factor alone; None unless the layout and clamps are the recorded
            ones and more than ``max_links`` links changed.
        """
        if not self._kept_for(layout, clamp):
            return None
        gone, came = self._changed_links(layout, tissue)
        return Chord(solver) if len(gone) + len(came) > self.max_links else None

    def chord(self, layout: DofLayout, clamp: np.ndarray, tissue, solver, planar: bool, twist: bool) -> Chord | None:
        """A :class:`Chord` for ``tissue`` (current state), or None if the kept factorisation does not apply.

        It does not apply for another layout or clamps, or when more than
        ``max_links`` links changed. Changed links enter the Woodbury
        correction through their link Hessians at the current state.

        Parameters
        ----------
        layout : DofLayout
            The current layout (must be the recorded one).
        clamp : ndarray of int
            The current clamped unknowns (must equal the recorded ones).
        tissue : Tissue
            The current state.
        solver
            The direct linear solver holding the kept factorisation.
        planar : bool
            Planar unknowns ``(x, y, theta_z)``.
        twist : bool
            Include the twist terms (eq ``Mtorque``) in the link Hessians.

        Returns
        -------
        Chord or None
        """
        if not self._kept_for(layout, clamp):
            return None
        gone, came = self._changed_links(layout, tissue)
        if len(gone) + len(came) > self.max_links:
            return None
        if not len(gone) and not len(came):
            return Chord(solver)
        blocks: dict[tuple[int, int], np.ndarray] = {}  # (a, b) -> change of the local Hessian
        for fields, select, sign in ((self.links, gone, -1.0), (_fields(tissue), came, 1.0)):
            if not len(select):
                continue
            sub = _Links(fields, select, tissue.positions, tissue.orientations)
            H = link_terms(sub, planar=planar, twist=twist, order=2).H
            for (i, j), h in zip(sub.links.tolist(), H, strict=True):
                blocks[(i, j)] = blocks.get((i, j), 0.0) + sign * h
        keys = list(blocks)
        parts = [self._link_columns(layout, solver, key) for key in keys]
        rows = np.concatenate([r for r, _, _ in parts])
        coef = np.concatenate([c for _, c, _ in parts])
        W = np.concatenate([w for _, _, w in parts], axis=1)
        return Chord(solver, rows, coef, _block_diagonal([blocks[k] for k in keys]), W)

    def _link_columns(self, layout: DofLayout, solver, key: tuple[int, int]):
        """``U^T`` rows (free-unknown indices, coefficients) of the link
        ``key = (a, b)`` and ``W = K_f^-1 U`` for it, cached while the
        factorisation is kept; one solve per link, so the numbers do not
        depend on which links were asked for together."""
        if key not in self._columns:
            b, m = layout.b, layout.m
            P = np.zeros((m, 2 * b))
            P[layout.iA, np.arange(b)] = layout.sA
            P[layout.iB, b + np.arange(b)] = layout.sB
            dof = np.concatenate([key[0] * b + np.arange(b), key[1] * b + np.arange(b)])
            free = layout.index[dof]
            free = np.where(np.isin(free, self.clamp), -1, free)
            rows = np.broadcast_to(free, (m, 2 * b)).copy()
            coef = np.where(rows >= 0, P, 0.0)
            U = np.zeros((layout.n_free + 1, m))
            np.add.at(U, (rows, np.broadcast_to(np.arange(m)[:, None], rows.shape)), coef)
            W = np.asarray(solver.solve(U[:-1])).reshape(layout.n_free, m)
            self._columns[key] = (np.where(rows >= 0, rows, layout.n_free), coef, W)
        return self._columns[key]

    def _changed_links(self, layout: DofLayout, tissue) -> tuple[np.ndarray, np.ndarray]:
        """Indices of the kept links that are gone (or changed stiffness) and
        of the tissue's links that are new (or changed), matched through
        their slots in the layout's pattern."""
        slot = _slots(layout)
        at_old = np.full(len(layout.pattern_links), -1)
        at_old[self.slot] = np.arange(len(self.slot))
        j = at_old[slot]
        both = np.flatnonzero(j >= 0)
        same = np.ones(len(both), bool)
        for name in STIFFNESSES:
            same &= self.links[name][j[both]] == getattr(tissue, name)[both]
        came = np.ones(len(slot), bool)
        came[both[same]] = False
        gone = np.ones(len(self.slot), bool)
        gone[j[both[same]]] = False
        return np.flatnonzero(gone), np.flatnonzero(came)

    # ----------------------------------------------------------- checkpoints
    def state(self) -> dict[str, np.ndarray]:
        """Arrays that restore this memory (empty if nothing is kept).

        Returns
        -------
        dict of ndarray
            ``factor_<field>`` link arrays, ``factor_clamp``, ``factor_slot``,
            ``factor_data`` and ``factor_shift`` (for checkpoints).
        """
        if not self.valid:
            return {}
        out = {f"factor_{k}": np.asarray(v) for k, v in self.links.items()}
        out.update(factor_clamp=self.clamp, factor_slot=self.slot, factor_data=self.data,
                   factor_shift=np.array(self.shift))
        return out

    def restore(self, arrays: dict[str, np.ndarray]) -> None:
        """Remember a :meth:`state` to refactorise once the layout exists (:meth:`apply_pending`).

        Parameters
        ----------
        arrays : dict of ndarray
            As returned by :meth:`state` (possibly with other, ignored keys);
            without ``factor_data`` nothing is kept.
        """
        self.clear()
        if "factor_data" in arrays:
            self._pending = {k: np.asarray(arrays[k]) for k in arrays if k.startswith("factor_")}

    def apply_pending(self, layout: DofLayout, solver) -> None:
        """Refactorise a restored matrix on ``layout``.

        A resumed run then repeats the uninterrupted run's operations bit for
        bit. Nothing happens if no state is pending, the pattern size differs
        or the solver is not direct.

        Parameters
        ----------
        layout : DofLayout
            The newly built layout (same pattern as when the state was saved).
        solver
            The linear solver to factorise with.
        """
        state, self._pending = self._pending, None
        if state is None or len(state["factor_data"]) != layout.nnz or not getattr(solver, "direct", False):
            return
        K = sp.csc_matrix((state["factor_data"], layout.indices, layout.indptr), shape=(layout.n_free,) * 2)
        shift = float(state["factor_shift"])
        solver.factor(K, shift, pattern=layout)
        links = SimpleNamespace(**{name: state[f"factor_{name}"] for name in _LINK_FIELDS})
        self.record(layout, state["factor_clamp"], links, K, shift)
        self.slot = state["factor_slot"]  # the saved factor's links, not those the layout is bound to now
