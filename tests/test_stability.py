"""The stability report of every result, checked against dense eigenvalues; saddles
are reported, not slid off; stable=True returns a minimum."""

from __future__ import annotations

import numpy as np
import pytest

import equitissue as et
from equitissue.solvers.stability import check_stability


def dense_spectrum(tissue, loads, planar):
    K, _ = et.stiffness_matrix(tissue, loads, planar=planar)
    w = np.linalg.eigvalsh(K.toarray())
    tiny = 1e-8 * np.abs(w).max()
    return w, int((w < -tiny).sum()), int((np.abs(w) <= tiny).sum())


def cases():
    sheet = et.random_sheet(80, seed=4, k1=0.01, k2=0.01)
    F0 = et.force_unit(sheet)
    soft = et.random_sheet(80, seed=4, k1=1e-3, k2=1e-3)
    return {
        "planar free tension": (sheet, et.scenes.uniaxial(sheet, force=F0), True),
        "planar free compression": (sheet, et.scenes.uniaxial(sheet, force=-0.3 * F0), True),
        "6N free tension, soft (wrinkling)": (soft, et.scenes.uniaxial(soft, force=2 * et.force_unit(soft)), False),
        "6N clamped": (sheet, et.scenes.clamp(sheet), False),
        "6N bending": (sheet, et.scenes.plate_bending(sheet, force=0.01 * F0), False),
    }


@pytest.mark.parametrize("name", list(cases()))
def test_report_matches_dense_eigenvalues(name):
    tissue, loads, planar = cases()[name]
    r = et.equilibrate(tissue, loads, planar=planar, tol=1e-11)
    assert r.converged and r.stability is not None
    w, negative, zero = dense_spectrum(r.tissue, loads, planar)
    s = r.stability
    assert s.negative_modes == negative, (name, s.negative_modes, negative, w[:4])
    assert s.zero_modes == zero, (name, s.zero_modes, zero)
    assert r.stable == (negative == 0)
    if negative:  # the reported lowest eigenvalue and mode are those of the dense matrix
        assert s.lowest_eigenvalue == pytest.approx(w[0], rel=1e-6)
        K, free = et.stiffness_matrix(r.tissue, loads, planar=planar)
        v = s.mode.reshape(-1)[free.reshape(-1)]
        np.testing.assert_allclose(K @ v, w[0] * v, atol=1e-6 * np.abs(w).max())


def test_dead_compression_of_a_free_sheet_stays_compressed_and_is_reported():
    t = et.random_sheet(400, seed=1, k1=0.01, k2=0.01)
    r = et.equilibrate(t, et.scenes.uniaxial(t, force=-0.5 * et.force_unit(t)))
    left = t.positions[:, 0] < 0.1 * np.sqrt(400)
    right = t.positions[:, 0] > 0.9 * np.sqrt(400)
    x = r.tissue.positions[:, 0]
    assert r.converged and r.iterations < 15  # 4 measured; it used to take 74 and turn around
    assert x[left].mean() > t.positions[left, 0].mean() and x[right].mean() < t.positions[right, 0].mean()
    assert r.stable is False and r.stability.negative_modes >= 1
    assert "dead compressive loads on a free body" in r.stability.message
    assert "scenes.stretch" in r.stability.message and "stable=True" in r.stability.message
    assert min(np.linalg.eigvalsh(S).min() for S in r.stability.rotation_stiffness) < 0


def test_stable_true_returns_a_minimum():
    t = et.random_sheet(200, seed=3, k1=0.01, k2=0.01)
    loads = et.scenes.uniaxial(t, force=-0.3 * et.force_unit(t))
    r = et.equilibrate(t, loads, stable=True)
    assert r.converged and r.stable is True
    _, negative, _ = dense_spectrum(r.tissue, loads, True)
    assert negative == 0


def test_stability_can_be_skipped_and_is_none_when_not_converged():
    t = et.random_sheet(60, seed=1)
    loads = et.scenes.uniaxial(t, force=et.force_unit(t))
    assert et.equilibrate(t, loads, stability=False).stable is None
    assert et.equilibrate(t, loads, max_iter=1).stability is None


def test_check_stability_on_its_own_and_tension_is_stable():
    t = et.random_sheet(100, seed=2, k1=0.02, k2=0.02)
    loads = et.scenes.uniaxial(t, force=et.force_unit(t))
    r = et.equilibrate(t, loads, stability=False)
    s = check_stability(r.tissue, loads)
    assert s.stable and s.method == "cholesky" and s.lowest_eigenvalue > 0
    assert all(np.linalg.eigvalsh(S).min() > 0 for S in s.rotation_stiffness)  # tension stiffens rotation


# ------------------------------------------------------------ displacement control
def test_stretch_prescribes_the_strain_and_reads_the_force():
    t = et.random_sheet(200, seed=5, k1=0.01, k2=0.01)
    low, high = et.scenes.stripes(t, "x")
    r = et.equilibrate(t, et.scenes.stretch(t, 0.04))
    gap0 = t.positions[high, 0].mean() - t.positions[low, 0].mean()
    gap = r.tissue.positions[high, 0].mean() - r.tissue.positions[low, 0].mean()
    assert r.converged and r.stable and gap == pytest.approx(1.04 * gap0, rel=1e-12)
    pull = r.reactions[high, 0].sum()
    assert pull > 0 and pull == pytest.approx(-r.reactions[low, 0].sum(), rel=1e-8)  # balanced
    dead = et.equilibrate(t, et.scenes.uniaxial(t, force=pull))  # the same force as a dead load
    assert r.tissue.positions[:, 0].std() == pytest.approx(dead.tissue.positions[:, 0].std(), rel=0.05)


def test_compressed_3d_sheet_is_a_saddle_and_stable_true_buckles_it():
    t = et.random_sheet(300, seed=1, k1=0.01, k2=0.01)
    loads = et.scenes.stretch(t, -0.02)
    flat = et.equilibrate(t, loads, planar=False)
    assert flat.converged and np.abs(flat.tissue.positions[:, 2]).max() < 1e-9
    assert flat.stable is False and flat.stability.negative_modes >= 1
    buckled = et.equilibrate(t, loads, planar=False, stable=True)
    assert buckled.converged and buckled.stable is True
    assert np.abs(buckled.tissue.positions[:, 2]).max() > 0.3  # 1.2 cell sizes measured
    low, high = et.scenes.stripes(t, "x")
    assert abs(buckled.reactions[high, 0].sum()) < 0.5 * abs(flat.reactions[high, 0].sum())  # post-buckling


def test_shear_displacement_moves_the_top_stripe():
    t = et.random_sheet(150, seed=2, k1=0.01, k2=0.01)
    low, high = et.scenes.stripes(t, "y")
    r = et.equilibrate(t, et.scenes.shear_displacement(t, 0.1))
    height = t.positions[high, 1].mean() - t.positions[low, 1].mean()
    shift = (r.tissue.positions[high, 0] - t.positions[high, 0]).mean()
    assert r.converged and shift == pytest.approx(0.1 * height, rel=1e-12)
    assert r.reactions[high, 0].sum() > 0 and np.array_equal(r.tissue.positions[low], t.positions[low])


def test_prescribe_rejects_bad_positions():
    t = et.random_sheet(30, seed=1)
    with pytest.raises(et.InvalidLoadsError, match="positions"):
        et.Loads(t).prescribe([0, 1], [[0.0, 0.0, np.nan], [1.0, 1.0, 0.0]])
    with pytest.raises(ValueError, match="strain"):
        et.scenes.stretch(t, -1.5)


@pytest.mark.parametrize("factor, planar", [(-0.01, None), (-0.003, None), (-0.01, False)])
def test_small_dead_compression_stays_compressed(factor, planar):
    # it used to turn around (-0.01 F0: 74 iterations to the stretched minimum; -0.003: no convergence)
    t = et.random_sheet(400, seed=1, k1=0.01, k2=0.01)
    r = et.equilibrate(t, et.scenes.uniaxial(t, force=factor * et.force_unit(t)), planar=planar)
    low, high = et.scenes.stripes(t, "x")
    x0, x = t.positions[:, 0], r.tissue.positions[:, 0]
    assert r.converged and r.iterations < 10 and r.stats["balancing_turns"] == 1
    assert x[high].mean() - x[low].mean() < x0[high].mean() - x0[low].mean()  # shorter, not turned around
    assert abs(x[low].mean() - x0[low].mean()) < 0.1
    assert r.stable is False and "dead compressive loads on a free body" in r.stability.message


def test_balancing_rotation_zeroes_the_moment_nearest_to_the_start():
    from equitissue.mechanics.geometry import expmap
    from equitissue.solvers.dofs import balancing_rotation

    rng = np.random.default_rng(4)
    r = rng.normal(size=(30, 3)) * [5.0, 5.0, 0.0]
    f = np.zeros_like(r)
    f[r[:, 0] < -3, 0], f[r[:, 0] > 3, 0] = 1.0, -1.0  # pushed together: a dead compression
    f[:, 0] -= f[:, 0].mean()  # no net force
    w = balancing_rotation(r, f, np.zeros_like(r), np.array([[0.0], [0.0], [1.0]]))
    q = (r - r.mean(axis=0)) @ expmap(w).T
    assert np.abs(np.cross(q, f).sum(axis=0)).max() < 1e-10
    assert abs(w[2]) < np.pi / 2 and w[0] == 0 and w[1] == 0  # the compressive balance, not the turned-around one


def test_superlu_does_not_report_a_saddle_as_stable():
    # an LU succeeds on indefinite matrices: it must not count as a proof of a minimum
    t = et.random_sheet(150, seed=1, k1=0.01, k2=0.01)
    loads = et.scenes.stretch(t, -0.02)
    lu = et.equilibrate(t, loads, planar=False, linear_solver="superlu")
    chol = et.equilibrate(t, loads, planar=False)
    assert lu.converged and chol.converged
    assert chol.stable is False and lu.stable is False
    assert lu.stability.method == "dense" and lu.stability.negative_modes == chol.stability.negative_modes
