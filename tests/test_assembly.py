"""Sparse assembly: the scatter map reproduces an explicit T^T H T assembly."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import random_state

from equitissue.mechanics.terms import link_terms
from equitissue.solvers.assembly import DofLayout


def dense_reference(tissue, H, planar):
    """K = sum_l T_l^T H_l T_l with d = r_B - r_A, written with explicit loops."""
    b = 3 if planar else 6
    p = 2 if planar else 3
    q = b - p
    m = p + 2 * q
    K = np.zeros((tissue.n_particles * b,) * 2)
    for l, (a, c) in enumerate(tissue.links):
        T = np.zeros((m, 2 * b))
        T[:p, :p] = -np.eye(p)  # d = r_B - r_A
        T[:p, b:b + p] = np.eye(p)
        T[p:p + q, p:b] = np.eye(q)  # theta_A
        T[p + q:, b + p:] = np.eye(q)  # theta_B
        idx = np.concatenate([a * b + np.arange(b), c * b + np.arange(b)])
        K[np.ix_(idx, idx)] += T.T @ H[l] @ T
    return K


@pytest.mark.parametrize("planar", [False, True])
@pytest.mark.parametrize("triangle", ["full", "lower"])
def test_matrix_matches_explicit_assembly(planar, triangle):
    t = random_state(10, seed=2)
    if planar:
        t.positions[:, 2] = 0.0
        t = type(t)(t.positions, t.links, k1=t.k1, k3=t.k3)
        t.positions[:, :2] += np.random.default_rng(0).normal(scale=0.1, size=(t.n_particles, 2))
    terms = link_terms(t, planar=planar, twist=True, order=2)
    b = 3 if planar else 6
    free = np.random.default_rng(1).random((t.n_particles, b)) > 0.2
    layout = DofLayout(t.n_particles, t.links, planar, free, triangle)
    K = layout.matrix(terms.H).toarray()
    ref = dense_reference(t, terms.H, planar)[np.ix_(free.ravel(), free.ravel())]
    if triangle == "lower":
        ref = np.tril(ref)
    assert np.abs(ref).max() > 0.1
    np.testing.assert_allclose(K, ref, atol=1e-13)


def test_gradient_blocks_match_forces(state3d):
    from equitissue import forces

    terms = link_terms(state3d, planar=False, twist=True, order=1)
    layout = DofLayout(state3d.n_particles, state3d.links, False, np.ones((state3d.n_particles, 6), bool))
    G = layout.gradient(terms.g)
    F, M = forces(state3d)
    np.testing.assert_allclose(-G[:, :3], F, atol=1e-12)
    np.testing.assert_allclose(-G[:, 3:], M, atol=1e-12)


def test_clamp_keeps_pattern_and_decouples():
    t = random_state(8, seed=4)
    terms = link_terms(t, planar=False, twist=True, order=2)
    layout = DofLayout(t.n_particles, t.links, False, np.ones((t.n_particles, 6), bool))
    K0 = layout.matrix(terms.H)
    K1 = layout.matrix(terms.H, clamp=np.array([3, 7]))
    assert (K0.indices == K1.indices).all() and (K0.indptr == K1.indptr).all()
    D = K1.toarray()
    for i in (3, 7):
        assert np.count_nonzero(D[i]) == 1 and np.count_nonzero(D[:, i]) == 1 and D[i, i] > 0


def test_pattern_superset_gives_same_matrix():
    """A layout built on a superset of links (absent ones zero) assembles the
    same matrix, also for links stored the other way round in the pattern."""
    t = random_state(10, seed=6)
    terms = link_terms(t, planar=False, twist=True, order=2)
    free = np.ones((t.n_particles, 6), bool)
    direct = DofLayout(t.n_particles, t.links, False, free).matrix(terms.H).toarray()
    extra = np.array([[0, 9], [3, 8]])
    extra = extra[[not any((e == l).all() or (e[::-1] == l).all() for l in t.links) for e in extra]]
    pattern = np.concatenate([t.links[::-1, ::-1], extra])  # reversed order and orientation
    layout = DofLayout(t.n_particles, t.links, False, free, pattern_links=pattern)
    np.testing.assert_allclose(layout.matrix(terms.H).toarray(), direct, atol=1e-14)
    with pytest.raises(KeyError):
        layout.bind(np.array([[1, 1]]))
