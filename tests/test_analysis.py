"""Moduli measurements: definitions checked on exact cases, physics on small sheets.

Tolerances are set from measured values (studies/RESULTS.md): on these small
sheets E2D/k3 = 1.28 at k1/k3 = 1e-3 (not the paper's ~1), nu2D = 0.315.
"""

from __future__ import annotations

import numpy as np
import pytest

import equitissue as et
from equitissue import analysis
from equitissue.solvers.linsolve import FactorizationError


@pytest.fixture(scope="module")
def lattice():
    """Triangular lattice: exactly isotropic in 2D linear elasticity, central springs:
    E2D = 2 k3 / sqrt(3), nu2D = 1/3, G2D = sqrt(3) k3 / 4."""
    return et.triangular_sheet(16, 18, k1=1e-4, k2=0.0)


def test_linear_fit_weights_and_cubic_profile():
    x = np.array([1.0, 2.0, 4.0])
    y = 3.0 * x + 1.0
    slope, r2, w = analysis.linear_fit(x, y)
    assert slope == pytest.approx(3.0) and r2 == pytest.approx(1.0) and w @ y == pytest.approx(slope)
    s = np.linspace(0.1, 10, 50)
    prof = analysis.cubic_profile(s, 10 * s**2 / 2 - s**3 / 6)  # Euler-Bernoulli cantilever, tip at 10
    assert prof["r2_clamped"] == pytest.approx(1.0) and prof["load_point"] == pytest.approx(10.0)
    assert 1 - prof["r2_quadratic"] > 1e3 * (1 - prof["r2_cubic"])


def test_effective_thickness_is_the_papers_formula():
    F, z, L, E2D = 0.3, 0.02, 17.0, 1.3
    EI = F * L**3 / (3 * z)  # eq flex
    assert analysis.effective_thickness(EI, E2D, L) == pytest.approx(2 * L * np.sqrt(F / (E2D * z)))


def test_uniaxial_on_isotropic_lattice(lattice):
    u = analysis.uniaxial_moduli(lattice, [0.01, 0.02, 0.03])
    # Stress is F / (y-extent); a lattice of 18 rows has an effective width of 18 row spacings, not
    # the 17 of its extent: +6% on E2D from that alone. Measured: middle gauge +6%, stripes +10%.
    assert u["E2D_middle"] == pytest.approx(2 / np.sqrt(3), rel=0.08)
    assert u["nu2D_middle"] == pytest.approx(1 / 3, abs=0.01)
    assert u["E2D"] == pytest.approx(2 / np.sqrt(3), rel=0.12)
    assert u["nu2D"] == pytest.approx(1 / 3, abs=0.02)


def test_shear_on_isotropic_lattice(lattice):
    g = analysis.shear_modulus(lattice, [0.01, 0.02, 0.03])
    G = np.sqrt(3) / 4
    assert g["G2D_middle"] == pytest.approx(G, rel=0.10)  # mean strain across the middle: measured 0.93 G
    assert 0.65 * G < g["G2D"] < 0.85 * G  # the paper's measure (free sides): measured 0.74 G


def test_uniaxial_physics_small_sheet():
    nus = []
    for k1 in (1e-3, 1e-1, 1.0, 1e1):
        u = analysis.uniaxial_moduli(et.random_sheet(150, seed=0, k1=k1))
        assert u["r2_L"] > 0.999 and u["max_strain"] < 0.3
        if k1 == 1e-3:
            assert u["E2D"] == pytest.approx(1.28, abs=0.1)  # paper: ~1 (it says "well approximated by k3")
            assert u["nu2D"] == pytest.approx(0.29, abs=0.05)  # measured 0.315
        nus.append(u["nu2D"])
    assert np.all(np.diff(nus) < 0) and nus[-1] < 0  # nu falls with k1, negative for k1 >> k3


def test_shear_physics_small_sheet():
    sheet = et.random_sheet(300, seed=1, k1=0.01)
    u = analysis.uniaxial_moduli(sheet)
    g = analysis.shear_modulus(sheet)
    iso = u["E2D_middle"] / (2 * (1 + u["nu2D_middle"]))
    assert g["G2D_middle"] == pytest.approx(iso, rel=0.15)


def test_bending_small_deflection():
    sheet = et.random_sheet(120, seed=0, k1=0.01, k2=0.01)
    b = analysis.bending_modulus(sheet)
    assert abs(b["nonlinearity"]) < 1e-3  # z linear in F
    assert b["EI"] == pytest.approx(b["EI_linear"], rel=1e-3)
    assert b["max_deflection"] == pytest.approx(0.01, rel=1e-2)
    assert b["r2_cubic"] > 0.99
    stiffer = analysis.bending_modulus(et.random_sheet(120, seed=0, k1=0.01, k2=1.0))
    assert stiffer["EI"] > 3 * b["EI"]


def test_unconverged_points_are_never_fitted():
    with pytest.raises(et.ConvergenceError):
        analysis.uniaxial_moduli(et.random_sheet(100, seed=0), max_iter=1)


def test_sensitivity_planar_k2_is_zero_and_rigid_modes_pinned():
    sheet = et.random_sheet(60, seed=2, k1=0.1)
    loads = et.scenes.uniaxial(sheet, 1.0)
    eq = et.equilibrate(sheet, loads, raise_on_failure=True)
    sens = analysis.equilibrium_sensitivity(eq.tissue, loads)
    assert np.abs(sens["k2"][0]).max() == 0.0
    assert np.abs(sens["k1"][0]).max() > 0.0


def test_tangent_moduli_are_the_small_load_limit_of_the_secant_ones(lattice):
    # one linear solve per load case = the limit of the continuation's gauges as F -> 0
    # (measured: stripe gauge equal to 3e-5, middle gauge to 2e-4 at F <= 0.03 F0: the loads' nonlinearity)
    lin = analysis.tangent_uniaxial_moduli(lattice)
    sec = analysis.uniaxial_moduli(lattice, [0.01, 0.02, 0.03])
    for key in ("E2D", "nu2D", "E2D_middle", "nu2D_middle"):
        assert lin[key] == pytest.approx(sec[key], rel=2e-3), key
    g_lin = analysis.tangent_shear_modulus(lattice)
    g_sec = analysis.shear_modulus(lattice, [0.01, 0.02, 0.03])
    for key in ("G2D", "G2D_middle"):
        assert g_lin[key] == pytest.approx(g_sec[key], rel=2e-3), key


def test_affine_gauge_bias_on_the_isotropic_lattice(lattice):
    # The affine gauge's only bias in tension is the width convention: stress F / (y-extent) with
    # 17 row spacings of extent for 18 rows. Measured: E2D_affine = 1.0595 x exact, rows/(rows-1) = 1.0588;
    # nu2D_affine = 0.3316. In shear the free ends make the stress non-uniform: measured 0.856 G (affine),
    # 0.926 G (middle), 0.741 G (stripes), the same at 288, 598 and 1292 particles.
    u = analysis.tangent_uniaxial_moduli(lattice)
    assert u["E2D_affine"] == pytest.approx(2 / np.sqrt(3) * 18 / 17, rel=3e-3)
    assert u["nu2D_affine"] == pytest.approx(1 / 3, abs=5e-3)
    g = analysis.tangent_shear_modulus(lattice)
    G = np.sqrt(3) / 4
    assert 0.82 * G < g["G2D_affine"] < 0.89 * G
    assert g["G2D"] < g["G2D_affine"] < g["G2D_middle"]


def test_affine_strain_recovers_an_affine_field():
    ref = np.random.default_rng(0).uniform(size=(30, 3))
    A = np.array([[0.01, 0.003], [-0.002, -0.004]])
    dr = np.zeros_like(ref)
    dr[:, :2] = ref[:, :2] @ A.T + [0.5, -0.2]
    eps = analysis.affine_strain(dr, ref, np.arange(30))
    assert eps == pytest.approx(0.5 * (A + A.T), abs=1e-14)


def test_pinned_linear_response_of_a_free_sheet_is_an_equilibrium_without_rigid_motion():
    sheet = et.random_sheet(100, seed=4, k1=0.01)
    loads = et.scenes.uniaxial(sheet, 1.0)
    dr, _ = analysis.linear_response(sheet, loads, pin_rigid=True)
    x = sheet.positions[:, :2] - sheet.positions[:, :2].mean(axis=0)
    assert np.abs(dr.mean(axis=0)).max() < 1e-12  # no rigid translation left
    assert abs(np.mean(x[:, 0] * dr[:, 1] - x[:, 1] * dr[:, 0])) < 1e-12  # nor rotation
    with pytest.raises(FactorizationError):
        analysis.linear_response(sheet, loads)  # free sample: K singular without pinning


def test_secant_moduli_exceed_tangent_ones_on_a_soft_sheet():
    # the paper's load range is not small strain: strain stiffening of a soft sheet (measured at N = 150,
    # k1/k3 = 1e-3: secant / tangent = 1.14 for the stripe gauge)
    sheet = et.random_sheet(150, seed=0, k1=1e-3)
    sec = analysis.uniaxial_moduli(sheet)
    lin = analysis.tangent_uniaxial_moduli(sheet)
    assert sec["E2D"] > 1.05 * lin["E2D"]


@pytest.mark.parametrize("measure", ["uniaxial_moduli", "shear_modulus", "bending_modulus", "continuation"])
@pytest.mark.parametrize("option", ["loads", "raise_on_failure"])
def test_an_option_the_measurement_sets_is_named_before_any_solve(measure, option):
    t = et.random_sheet(40, seed=1)
    before = t.positions.copy()
    args = (t, et.scenes.uniaxial, [0.1]) if measure == "continuation" else (t,)
    with pytest.raises(TypeError, match=rf"^{measure}: '{option}' is set by the measurement"):
        getattr(analysis, measure)(*args, **{option: None})
    assert np.array_equal(t.positions, before)
