"""The block ordering of superset patterns (equitissue/solvers/ordering.py) and CHOLMOD with it."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

import equitissue as et
from equitissue.solvers.assembly import DofLayout
from equitissue.solvers.linsolve import Cholmod
from equitissue.solvers.ordering import BlockOrdering

cholmod = pytest.importorskip("sksparse.cholmod")


def _layout(planar: bool, clamp: bool = False):
    """A layout on links plus extra pairs (a plasticity-like superset pattern), some unknowns held."""
    t = et.random_sheet(80, seed=4)
    extra = np.array([[0, 40], [3, 70], [10, 11], [25, 60]])
    pattern = np.concatenate([t.links, extra])
    b = 3 if planar else 6
    free = np.ones((t.n_particles, b), bool)
    if clamp:
        free[:5, :2] = False
        free[7] = False  # a particle without unknowns
    return t, DofLayout(t.n_particles, t.links, planar, free, "lower", pattern_links=pattern)


def _matrix(layout, shift: float, seed: int = 0) -> sp.csc_matrix:
    """A symmetric matrix on the layout's lower pattern: random entries, diagonal ``shift``."""
    rng = np.random.default_rng(seed)
    n = layout.n_free
    L = sp.csc_matrix((rng.standard_normal(layout.nnz), layout.indices, layout.indptr), shape=(n, n))
    full = L + sp.tril(L, -1).T
    full = full + sp.diags(np.full(n, shift) - full.diagonal())
    return sp.tril(full).tocsc()


@pytest.mark.parametrize("planar,clamp", [(True, False), (False, False), (True, True), (False, True)])
def test_reordered_matrix_is_the_permuted_lower_triangle(planar, clamp):
    _, layout = _layout(planar, clamp)
    K = _matrix(layout, 50.0)
    order = BlockOrdering(K, layout.owners, cholmod.analyze)
    full = (K + sp.tril(K, -1).T).toarray()
    expect = np.tril(full[np.ix_(order.perm, order.perm)])
    np.testing.assert_array_equal(order.matrix(K).toarray(), expect)
    owners = layout.owners[order.perm]  # each particle's unknowns stay together, in their old order
    starts = np.flatnonzero(np.r_[True, owners[1:] != owners[:-1]])
    assert len(starts) == len(np.unique(owners))
    assert np.all(np.diff(order.perm)[owners[1:] == owners[:-1]] == 1)


@pytest.mark.parametrize("planar", [True, False])
def test_cholmod_with_the_block_ordering_solves_the_same_system(planar):
    _, layout = _layout(planar, clamp=True)
    K = _matrix(layout, 50.0, seed=1)
    full = (K + sp.tril(K, -1).T).toarray()
    rhs = np.random.default_rng(2).standard_normal((layout.n_free, 3))
    solver = Cholmod()
    solver.factor(K, 0.0, pattern=layout)
    assert solver._ordering is not None
    np.testing.assert_allclose(full @ solver.solve(rhs), rhs, atol=1e-10)
    np.testing.assert_allclose(full @ solver.solve(rhs[:, 0]), rhs[:, 0], atol=1e-10)
    solver.factor(K, 2.5, pattern=layout)  # a shift, the same analysis
    np.testing.assert_allclose((full + 2.5 * np.eye(layout.n_free)) @ solver.solve(rhs[:, 1]), rhs[:, 1], atol=1e-10)
    assert solver.analyses == 1


def test_indefinite_factor_counts_negative_eigenvalues_under_the_ordering():
    _, layout = _layout(True)
    K = _matrix(layout, 0.5, seed=3)  # diagonal too small: indefinite
    full = (K + sp.tril(K, -1).T).toarray()
    solve, negative = Cholmod().factor_indefinite(K, pattern=layout)
    assert negative == int((np.linalg.eigvalsh(full) < 0).sum()) > 0
    rhs = np.arange(layout.n_free, dtype=float)
    np.testing.assert_allclose(full @ solve(rhs), rhs, atol=1e-7 * np.abs(rhs).max())


def test_duplicate_entries_are_refused():
    _, layout = _layout(True)
    K = _matrix(layout, 50.0).tocoo()
    rows, cols, data = np.r_[K.row, K.row[0]], np.r_[K.col, K.col[0]], np.r_[K.data, 1.0]  # entry 0 twice
    order = np.lexsort((rows, cols))
    indptr = np.r_[0, np.cumsum(np.bincount(cols, minlength=K.shape[0]))]
    raw = sp.csc_matrix((data[order], rows[order], indptr), shape=K.shape)  # kept as given: not summed
    assert raw.nnz == K.nnz + 1
    with pytest.raises(ValueError, match="duplicate entries"):
        BlockOrdering(raw, layout.owners, cholmod.analyze)


def test_links_only_patterns_keep_cholmods_own_ordering():
    t = et.random_sheet(40, seed=1)
    layout = DofLayout(t.n_particles, t.links, True, np.ones((t.n_particles, 3), bool), "lower")
    assert layout.owners is None
    solver = Cholmod()
    solver.factor(_matrix(layout, 50.0), 0.0, pattern=layout)
    assert solver._ordering is None
