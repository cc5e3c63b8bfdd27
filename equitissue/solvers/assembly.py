"""Sparse assembly of the gradient and stiffness matrix of ``Pi``.

A particle owns a block of ``b`` unknowns: ``(x, y, z, theta_x, theta_y,
theta_z)`` in space, ``(x, y, theta_z)`` in the plane. A link's local
Hessian in ``(d, theta_A, theta_B)`` (``d = r_B - r_A``) maps to four
``b x b`` blocks: (A, A), (B, B), (A, B) and its transpose. The sparsity
pattern and the scatter ("gather") map from block entries to CSC data are
computed once per topology and set of unknowns (:class:`DofLayout`) and
reused every Newton iteration: one bincount for the diagonal blocks and one
fancy-indexed gather produce the CSC data array.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from ..tissue import pair_keys

__all__ = ["DofLayout", "POSITION", "ROTATION"]

#: Components of a particle block that are translations / rotations, and
#: their lab axes, for the spatial (b=6) and planar (b=3) layouts.
POSITION = {6: np.array([0, 1, 2]), 3: np.array([0, 1])}
ROTATION = {6: np.array([0, 1, 2]), 3: np.array([2])}


def _local_maps(b: int) -> tuple[np.ndarray, ...]:
    """Local variable index and sign of each block component at ends A and B.

    Local variables are ``(d, theta_A, theta_B)``; ``d = r_B - r_A`` so the
    translation of A enters with sign -1.
    """
    p = len(POSITION[b])
    q = b - p
    iA = np.concatenate([np.arange(p), p + np.arange(q)])
    iB = np.concatenate([np.arange(p), p + q + np.arange(q)])
    sA = np.concatenate([-np.ones(p), np.ones(q)])
    sB = np.ones(b)
    return iA, sA, iB, sB


class DofLayout:
    """Unknowns, sparsity pattern and scatter map for one topology.

    Parameters
    ----------
    n_particles : int
    links : ndarray (L, 2)
    planar : bool
        Block size 3 (x, y, theta_z) if True, else 6.
    free : ndarray (N, b) of bool
        Which unknowns are solved; the others are eliminated (held fixed).
    triangle : {"full", "lower"}
        Assemble the whole symmetric matrix or only its lower triangle
        (CHOLMOD reads only the lower triangle).
    pattern_links : ndarray (P, 2), optional
        A superset of ``links`` to build the sparsity pattern on (e.g. every
        candidate pair of a plasticity run): absent links contribute zeros, so
        the pattern, and with it CHOLMOD's symbolic analysis, survives link
        insertions and removals (:meth:`bind`).
    """

    def __init__(self, n_particles: int, links: np.ndarray, planar: bool, free: np.ndarray,
                 triangle: str = "full", pattern_links: np.ndarray | None = None) -> None:
        b = 3 if planar else 6
        self.b, self.planar, self.triangle = b, planar, triangle
        self.n_particles = n_particles
        self.pattern_links = np.asarray(links if pattern_links is None else pattern_links, dtype=np.int64)
        self._pattern_keys = None
        self.slot = None
        self.links = links
        self.free = np.asarray(free, bool).reshape(n_particles, b)
        flat = self.free.ravel()
        self.n_free = int(flat.sum())
        self.index = np.full(flat.size, -1, dtype=np.int64)
        self.index[flat] = np.arange(self.n_free)
        self.iA, self.sA, self.iB, self.sB = _local_maps(b)
        m = 9 if b == 6 else 4
        self.m = m
        # Flattened (m*m) positions and signs of the local Hessian entries
        # feeding each block entry (row r, column c).
        r, c = np.divmod(np.arange(b * b), b)
        self.hAA = self.iA[r] * m + self.iA[c]
        self.hBB = self.iB[r] * m + self.iB[c]
        self.hAB = self.iA[r] * m + self.iB[c]
        self.sAA = self.sA[r] * self.sA[c]
        self.sBB = self.sB[r] * self.sB[c]
        self.sAB = self.sA[r] * self.sB[c]
        self._build_pattern()
        self.bind(links)

    def bind(self, links: np.ndarray) -> None:
        """Use this layout for the links ``links`` (a subset of the pattern links).

        Raises
        ------
        KeyError
            If a link is not in the pattern (the caller must rebuild the layout).
        """
        links = np.asarray(links, dtype=np.int64)
        n = self.n_particles
        if links is self.pattern_links or (len(links) == len(self.pattern_links)
                                           and np.array_equal(links, self.pattern_links)):
            self.slot = None
        else:
            if self._pattern_keys is None:
                keys = pair_keys(self.pattern_links, n)
                self._pattern_order = np.argsort(keys)
                self._pattern_keys = keys[self._pattern_order]
            keys = pair_keys(links, n)
            at = np.searchsorted(self._pattern_keys, keys).clip(0, len(self._pattern_keys) - 1)
            missing = self._pattern_keys[at] != keys if len(keys) else np.zeros(0, bool)
            if missing.any():
                raise KeyError(f"link {int(np.flatnonzero(missing)[0])} is not in the sparsity pattern")
            self.slot = self._pattern_order[at]
            # links stored the other way round in the pattern get transposed blocks
            self.flipped = self.pattern_links[self.slot, 0] != links[:, 0]
        self.links = links
        # Incidence matrices (N x L) of the A and B ends: sums over a
        # particle's links become one sparse-dense product.
        L = len(links)
        ones, starts = np.ones(L), np.arange(L + 1)
        self._SA = sp.csc_matrix((ones, links[:, 0].copy(), starts), shape=(n, L))  # one entry per column
        self._SB = sp.csc_matrix((ones, links[:, 1].copy(), starts), shape=(n, L))
        self._difference = sp.csr_matrix((np.tile([-1.0, 1.0], L), links.ravel(), 2 * np.arange(L + 1)),
                                         shape=(L, n))

    def link_differences(self, x: np.ndarray) -> np.ndarray:
        """``x_B - x_A`` for every bound link (L, k), from per-particle ``x`` (N, k)."""
        return np.asarray(self._difference @ x)

    # -------------------------------------------------------------- pattern
    def _build_pattern(self) -> None:
        """CSC pattern and gather map, built block by block without sorting
        scalar entries: blocks are sorted once (by block column, then row) and
        each block's ``b x b`` entries are placed at their computed CSC
        positions, then eliminated unknowns (and, for ``"lower"``, the upper
        triangle) are dropped in order."""
        b, n, L = self.b, self.n_particles, len(self.pattern_links)
        a, c = self.pattern_links[:, 0], self.pattern_links[:, 1]
        # Blocks: diagonal (i, i) -> values [i*b*b ...]; (A, B) -> AB values;
        # (B, A) -> AB values transposed.
        brow = np.concatenate([np.arange(n), a, c])
        bcol = np.concatenate([np.arange(n), c, a])
        transposed = np.concatenate([np.zeros(n + L, bool), np.ones(L, bool)])
        base = np.concatenate([np.arange(n) * b * b, n * b * b + np.arange(L) * b * b,
                               n * b * b + np.arange(L) * b * b])
        if self.triangle == "lower":
            upper = brow < bcol
            brow, bcol, transposed, base = brow[~upper], bcol[~upper], transposed[~upper], base[~upper]
        order = np.argsort(bcol * n + brow)
        brow, bcol, transposed, base = brow[order], bcol[order], transposed[order], base[order]
        bptr = np.concatenate([[0], np.cumsum(np.bincount(bcol, minlength=n))])
        first = bptr[bcol]
        nb = (bptr[1:] - bptr[:-1])[bcol]
        r = np.arange(b)
        # CSC position of entry (block k, column c, row r) before elimination
        pos = ((first * b * b + (np.arange(len(brow)) - first) * b)[:, None, None]
               + r[None, :, None] * (nb * b)[:, None, None] + r[None, None, :])
        rc = r[None, :] * b + r[:, None]  # [c, r] -> r*b + c (row-major block storage)
        src = base[:, None, None] + np.where(transposed[:, None, None], rc.T[None], rc[None])
        idx = self.index.reshape(n, b)
        rows = np.broadcast_to(idx[brow][:, None, :], pos.shape)
        cols = np.broadcast_to(idx[bcol][:, :, None], pos.shape)
        keep = (rows >= 0) & (cols >= 0)
        if self.triangle == "lower":
            keep &= rows >= cols
        total = pos.size
        ordered = np.empty(total, dtype=np.int64)
        ordered[pos.ravel()] = np.arange(total)
        sel = ordered[keep.ravel()[ordered]]
        self.gather = src.ravel()[sel]
        ri = rows.ravel()[sel]
        ci = cols.ravel()[sel]
        self.indices = ri.astype(np.int32 if self.n_free < 2**31 else np.int64)
        counts = np.bincount(ci, minlength=self.n_free)
        self.indptr = np.concatenate([[0], np.cumsum(counts)]).astype(self.indices.dtype)
        self.nnz = len(self.gather)

    # ------------------------------------------------------------ assembly
    def gradient(self, g_local: np.ndarray) -> np.ndarray:
        """Particle gradient blocks (N, b) from local link gradients (L, m)."""
        gA = g_local[:, self.iA] * self.sA
        gB = g_local[:, self.iB] * self.sB
        return np.asarray(self._SA @ gA + self._SB @ gB)

    def matrix(self, H_local: np.ndarray, diagonal: np.ndarray | None = None,
               clamp: np.ndarray | None = None) -> sp.csc_matrix:
        """The stiffness matrix restricted to the free unknowns (CSC).

        Parameters
        ----------
        H_local : ndarray (L, m, m)
            Local link Hessians.
        diagonal : ndarray (N, b), optional
            Extra diagonal stiffness per unknown (anchor springs ``k0``, eq ``fix1``).
        clamp : ndarray of int, optional
            Free-unknown indices to hold fixed for this matrix only: their rows
            and columns are zeroed and their diagonal set to the mean diagonal,
            keeping the sparsity pattern (and so CHOLMOD's symbolic analysis).
        """
        n, b = self.n_particles, self.b
        Hf = H_local.reshape(len(H_local), -1)
        blockA = Hf[:, self.hAA] * self.sAA
        blockB = Hf[:, self.hBB] * self.sBB
        diag = np.asarray(self._SA @ blockA + self._SB @ blockB).ravel()
        if diagonal is not None:
            diag.reshape(n, b, b)[:, np.arange(b), np.arange(b)] += diagonal
        ab = Hf[:, self.hAB] * self.sAB
        if self.slot is not None:
            if self.flipped.any():
                ab[self.flipped] = ab[self.flipped].reshape(-1, b, b).transpose(0, 2, 1).reshape(-1, b * b)
            full = np.zeros((len(self.pattern_links), b * b))
            full[self.slot] = ab
            ab = full
        values = np.concatenate([diag, ab.ravel()])
        data = values[self.gather]
        if clamp is not None and len(clamp):
            off, diag_at, all_diag = self._clamp_positions(clamp)
            data[off] = 0.0
            data[diag_at] = float(np.abs(data[all_diag]).mean())
        return sp.csc_matrix((data, self.indices, self.indptr), shape=(self.n_free, self.n_free))

    def _clamp_positions(self, clamp: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Data positions of clamped rows/columns, of their diagonal entries and
        of all diagonal entries (cached for the last clamp set)."""
        key = np.asarray(clamp).tobytes()
        if getattr(self, "_clamp_key", None) != key:
            cols = np.repeat(np.arange(self.n_free), np.diff(self.indptr))
            hit = np.zeros(self.n_free, bool)
            hit[clamp] = True
            on = hit[self.indices] | hit[cols]
            is_diag = self.indices == cols
            self._clamp_cache = (np.flatnonzero(on), np.flatnonzero(on & is_diag), np.flatnonzero(is_diag))
            self._clamp_key = key
        return self._clamp_cache

    def restrict(self, blocks: np.ndarray) -> np.ndarray:
        """Free part of a per-particle array (N, b) as a vector (n_free,)."""
        return blocks.reshape(-1)[self.free.ravel()]

    def expand(self, vector: np.ndarray) -> np.ndarray:
        """Per-particle blocks (N, b) from a free-unknown vector, zeros elsewhere."""
        out = np.zeros(self.n_particles * self.b)
        out[self.free.ravel()] = vector
        return out.reshape(self.n_particles, self.b)
