"""Fill-reducing orderings that keep each particle's unknowns together.

CHOLMOD orders the unknowns of the stiffness matrix itself (AMD, and METIS
where AMD fills badly). The ``b`` unknowns of a particle share one row
pattern, so the matrix is really a graph of particles. Ordering that graph
and numbering each particle's unknowns consecutively keeps every particle's
block inside one supernode. Measured on the plasticity pattern (links plus
candidate pairs) of a remodelled 1e4-cell sheet, 3N, one thread:
``nnz(L)`` 2.76 -> 2.47 million and a refactorisation 48 -> 38 ms with METIS
on the particle graph (AMD there: the same fill as CHOLMOD's, 42 ms);
``studies/BENCHMARKS.md``, "Block ordering". On a pattern of the links
alone CHOLMOD's own AMD was as good, so only superset patterns use it
(:class:`~.assembly.DofLayout` offers ``owners`` then). The expanded
permutation is applied to the matrix by one gather of its data
(:meth:`BlockOrdering.matrix`); CHOLMOD analyses the result in the natural
order.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

__all__ = ["PARTICLE_ORDERING", "BlockOrdering"]

#: CHOLMOD's ordering methods for the particle graph, the first that works
#: (a CHOLMOD built without METIS falls back to AMD). On the plasticity
#: pattern of a remodelled 1e4-cell sheet METIS gave 10% less fill than AMD
#: for about 30 ms more per analysis (``studies/BENCHMARKS.md``, "Block ordering").
PARTICLE_ORDERING = ("metis", "amd")


class BlockOrdering:
    """A permutation of the unknowns, particle by particle, and its action on a fixed sparsity pattern.

    Parameters
    ----------
    K : scipy.sparse.csc_matrix
        Lower triangle of the symmetric matrix (only its pattern is read).
    owners : ndarray (n,) of int
        The particle of each unknown.
    analyze : callable
        CHOLMOD's ``analyze`` (scikit-sparse).

    Attributes
    ----------
    perm : ndarray (n,) of int
        New position ``k`` holds old unknown ``perm[k]``: the reordered matrix is ``K[perm][:, perm]``.
    """

    def __init__(self, K: sp.csc_matrix, owners: np.ndarray, analyze) -> None:
        n = K.shape[0]
        owners = np.asarray(owners, dtype=np.int64)
        cols = np.repeat(np.arange(n), np.diff(K.indptr))
        rows = np.asarray(K.indices, dtype=np.int64)
        first = np.ones(n, dtype=bool)  # each particle's first unknown: their entries are the particle graph
        first[1:] = owners[1:] != owners[:-1]
        edge = first[rows] & first[cols]
        order = _particle_order(owners[rows[edge]], owners[cols[edge]], int(owners.max(initial=-1)) + 1, analyze)
        self.perm = _expanded(order, owners)
        position = np.empty(n, dtype=np.int64)
        position[self.perm] = np.arange(n)
        r, c = position[rows], position[cols]
        # the reordered lower triangle, entry k of K at CSC slot gather^-1[k] (scipy's C conversion sorts)
        slots = sp.coo_matrix((np.arange(1, len(r) + 1, dtype=float), (np.maximum(r, c), np.minimum(r, c))),
                              shape=K.shape).tocsc()
        slots.sort_indices()
        if slots.nnz != len(r):
            raise ValueError("BlockOrdering: the matrix has duplicate entries (sum them first)")
        self.gather = slots.data.astype(np.int64) - 1
        self.indices = slots.indices.astype(K.indices.dtype)
        self.indptr = slots.indptr.astype(K.indptr.dtype)
        self.shape = K.shape

    def matrix(self, K: sp.csc_matrix) -> sp.csc_matrix:
        """The lower triangle of ``K[perm][:, perm]`` (``K`` on the pattern this ordering was made for)."""
        return sp.csc_matrix((K.data[self.gather], self.indices, self.indptr), shape=self.shape)

    def solver(self, solve):
        """``x -> K^-1 x`` from the reordered matrix's ``y -> Kp^-1 y`` (``rhs`` (n,) or (n, k))."""

        def permuted(rhs: np.ndarray) -> np.ndarray:
            rhs = np.asarray(rhs)
            x = np.empty(rhs.shape, dtype=np.result_type(rhs, float))
            x[self.perm] = np.asarray(solve(rhs[self.perm])).reshape(rhs.shape)
            return x

        return permuted


def _particle_order(a: np.ndarray, b: np.ndarray, n_particles: int, analyze) -> np.ndarray:
    """CHOLMOD's fill-reducing order of the graph with an edge for every entry (a, b)."""
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    diag = np.arange(n_particles)
    G = sp.csc_matrix((np.ones(len(lo) + n_particles), (np.concatenate([hi, diag]), np.concatenate([lo, diag]))),
                      shape=(n_particles, n_particles))
    for method in PARTICLE_ORDERING[:-1]:
        try:
            return np.asarray(analyze(G, mode="simplicial", ordering_method=method).P(), dtype=np.int64)
        except Exception:  # noqa: BLE001 - scikit-sparse raises its own CholmodError for a missing method
            continue
    return np.asarray(analyze(G, mode="simplicial", ordering_method=PARTICLE_ORDERING[-1]).P(), dtype=np.int64)


def _expanded(order: np.ndarray, owners: np.ndarray) -> np.ndarray:
    """Unknowns sorted by the rank of their particle in ``order``, each particle's in their old order."""
    rank = np.empty(len(order), dtype=np.int64)
    rank[order] = np.arange(len(order))
    return np.lexsort((np.arange(len(owners)), rank[owners]))
