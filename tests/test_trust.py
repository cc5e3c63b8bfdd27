"""Trust-region steps (solvers/trust.py) and Newton's use of them."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

import equitissue as et
from equitissue.solvers.trust import TrustRadius, model_decrease, steihaug, symmetric_operator


def _system(eigenvalues, seed=0):
    rng = np.random.default_rng(seed)
    Q, _ = np.linalg.qr(rng.normal(size=(len(eigenvalues), len(eigenvalues))))
    return Q @ np.diag(eigenvalues) @ Q.T, rng.normal(size=len(eigenvalues))


def _identity(r):
    return r.copy()


def test_interior_solution_is_the_newton_step():
    K, g = _system(np.linspace(1.0, 10.0, 12))
    cg = steihaug(lambda v: K @ v, _identity, g, radius=1e6, rtol=1e-12)
    assert cg.reason == "converged" and not cg.on_boundary
    np.testing.assert_allclose(cg.step, -np.linalg.solve(K, g), rtol=1e-9, atol=1e-12)


def test_exact_preconditioner_gives_newton_in_one_iteration():
    K, g = _system(np.linspace(0.5, 40.0, 15), seed=1)
    Kinv = np.linalg.inv(K)
    cg = steihaug(lambda v: K @ v, lambda r: Kinv @ r, g, radius=1e6, rtol=1e-10)
    assert cg.iterations == 1
    np.testing.assert_allclose(cg.step, -Kinv @ g, rtol=1e-9)
    assert np.isclose(cg.m_norm, np.sqrt(g @ Kinv @ g))


def test_small_radius_stops_on_the_boundary_and_beats_the_cauchy_point():
    K, g = _system(np.linspace(1.0, 10.0, 12), seed=2)
    radius = 0.05 * np.linalg.norm(np.linalg.solve(K, g))
    cg = steihaug(lambda v: K @ v, _identity, g, radius)
    assert cg.reason == "boundary"
    assert np.isclose(np.linalg.norm(cg.step), radius)
    cauchy = -radius * g / np.linalg.norm(g)  # steepest descent to the boundary (K positive definite here)
    tau = min(1.0, np.linalg.norm(g) ** 3 / (radius * (g @ K @ g)))
    cauchy = tau * cauchy
    matvec = symmetric_operator(sp.csc_matrix(K), "full")
    assert model_decrease(matvec, g, cg.step) <= model_decrease(matvec, g, cauchy) + 1e-14


def test_negative_curvature_goes_to_the_boundary_along_it():
    K, g = _system(np.array([-2.0, -0.5, 1.0, 3.0, 5.0, 8.0]), seed=3)
    radius = 0.7
    cg = steihaug(lambda v: K @ v, _identity, g, radius)
    assert cg.reason == "negative_curvature"
    assert np.isclose(np.linalg.norm(cg.step), radius)
    # an indefinite model decreases more than the best positive definite (projected) step of that length
    lam, Q = np.linalg.eigh(K)
    Kp = Q @ np.diag(np.abs(lam)) @ Q.T
    sp_ = -np.linalg.solve(Kp, g)
    sp_ *= min(1.0, radius / np.linalg.norm(sp_))
    assert model_decrease(lambda v: K @ v, g, cg.step) < model_decrease(lambda v: K @ v, g, sp_)


def test_lower_triangle_operator_matches_the_full_matrix():
    K, _ = _system(np.linspace(-1.0, 4.0, 9), seed=4)
    v = np.arange(9.0)
    lower = sp.tril(sp.csc_matrix(K), format="csc")
    np.testing.assert_allclose(symmetric_operator(lower, "lower")(v), K @ v, rtol=1e-12, atol=1e-12)


def test_radius_rules():
    tr = TrustRadius(radius=1.0)
    assert not tr.update(-1.0, 1.0, True) and tr.radius == 0.25  # rejected and shrunk
    assert tr.update(0.9, 0.25, True) and tr.radius == 0.5  # good and on the boundary: doubled
    assert tr.update(0.9, 0.1, False) and tr.radius == 0.5  # interior: unchanged
    assert not tr.update(float("nan"), 0.5, False) and tr.radius == 0.125


@pytest.mark.parametrize("eigenvalues, seed", [(np.array([-2.0, -0.5, 1.0, 3.0, 5.0, 8.0]), 3),
                                                (np.linspace(1.0, 10.0, 12), 2),
                                                (np.linspace(0.1, 1e3, 40), 5)])
def test_a_smaller_radius_cut_from_the_recorded_path_equals_a_new_run(eigenvalues, seed):
    K, g = _system(eigenvalues, seed=seed)
    products = []

    def matvec(v):
        products.append(1)
        return K @ v

    first = steihaug(matvec, _identity, g, radius=2.0, rtol=1e-10, max_iter=30)
    for radius in (2.0, 0.9, 0.3, 0.05, 1e-4):
        n = len(products)
        cut = first.path.within(radius)
        assert len(products) == n  # no product with K
        new = steihaug(lambda v: K @ v, _identity, g, radius, rtol=1e-10, max_iter=30)
        assert (cut.reason, cut.iterations, cut.m_norm) == (new.reason, new.iterations, new.m_norm)
        assert np.array_equal(cut.step, new.step)  # bit for bit
    with pytest.raises(ValueError, match="radius"):
        first.path.within(3.0)


@pytest.fixture(scope="module")
def sheared():
    s = et.random_sheet(300, seed=3, k1=0.01, k2=0.01)
    return s, et.scenes.shear(s, force=8.0 * et.force_unit(s))


def test_trust_region_newton_reaches_the_line_search_equilibrium_in_fewer_iterations(sheared):
    s, loads = sheared
    tr = et.equilibrate(s, loads, continuation=False)
    ls = et.equilibrate(s, loads, continuation=False, globalization="line-search")
    assert tr.converged and ls.converged
    assert tr.stats["trust_steps"] > 0 and ls.stats["trust_steps"] == 0
    assert ls.stats["projected_steps"] > 0
    assert tr.iterations < ls.iterations
    assert tr.stats["factorizations"] < ls.stats["factorizations"]
    np.testing.assert_allclose(tr.tissue.positions, ls.tissue.positions, atol=1e-7)
    assert tr.stable and ls.stable


def test_globalization_name_is_checked(sheared):
    s, loads = sheared
    with pytest.raises(ValueError, match="globalization"):
        et.equilibrate(s, loads, globalization="dogleg")

