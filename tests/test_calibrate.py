"""Exact sensitivities against finite differences of whole solves; calibration round trips."""

from __future__ import annotations

import numpy as np
import pytest

import equitissue as et
from equitissue import analysis
from equitissue.analysis.calibrate import CalibrationError, calibrate

BASE = dict(k1=0.05, k2=0.2, k3=1.0)


def sheet(n: int = 80, seed: int = 3, **k):
    return et.random_sheet(n, seed=seed, **{**BASE, **k})


@pytest.mark.parametrize("measure, keys, forces", [
    (analysis.uniaxial_moduli, ("E2D", "nu2D"), [0.5, 1.5]),
    (analysis.shear_modulus, ("G2D",), [0.5, 1.5]),
    (analysis.bending_modulus, ("EI",), [1e-4, 3e-4]),
])
def test_sensitivities_match_finite_differences(measure, keys, forces):
    exact = measure(sheet(), forces, sensitivities=("k1", "k2", "k3"))
    for p in ("k1", "k2", "k3"):
        h = 1e-5 * BASE[p]
        up = measure(sheet(**{p: BASE[p] + h}), forces)
        down = measure(sheet(**{p: BASE[p] - h}), forces)
        for key in keys:
            fd = (up[key] - down[key]) / (2 * h)
            scale = max(abs(exact[f"d{key}_d{q}"]) for q in ("k1", "k2", "k3"))
            assert exact[f"d{key}_d{p}"] == pytest.approx(fd, abs=1e-5 * scale), (key, p)


def test_round_trip_all_targets():
    k = dict(k1=0.05, k2=0.2, k3=2.0)
    t = et.random_sheet(100, seed=1, **k)
    u = analysis.uniaxial_moduli(t)
    b = analysis.bending_modulus(t)
    w = analysis.effective_thickness(b["EI"], u["E2D"], b["width"])
    c = calibrate(E2D=u["E2D"], nu2D=u["nu2D"], thickness=w, sheet=t, spread_sheets=0)
    assert c.converged and c.free == ("k1", "k2")
    assert c.k1_over_k3 == pytest.approx(0.05 / 2.0, rel=2e-3)
    assert c.k2_over_k3 == pytest.approx(0.2 / 2.0, rel=2e-3)
    assert c.k3 == pytest.approx(2.0, rel=1e-3)
    assert c.achieved["thickness"] == pytest.approx(w, rel=2e-4)
    assert "requested" in c.table()


def test_E2D_only_is_closed_form_and_physical_units():
    t = et.random_sheet(100, seed=0)
    c = calibrate(E=1e3, thickness=10e-6, cell_size=10e-6, sheet=t, k2_over_k3=0.01, spread_sheets=0)
    assert c.units == "SI" and c.free == ("k2",)
    assert c.achieved["E2D"] == pytest.approx(1e3 * 10e-6, rel=1e-12)  # E2D = E w
    assert c.achieved["thickness"] == pytest.approx(10e-6, rel=2e-4)
    assert c.k1 == pytest.approx(0.01 * c.k3 * (10e-6) ** 2)
    assert 1e-8 < c.F0 < 1e-6  # k3 d0 ~ E w d0, the paper's estimate is 300 nN for w = 30 um
    c2 = calibrate(E2D=3.0, sheet=t)
    assert c2.iterations == 0 and c2.achieved["E2D"] == pytest.approx(3.0)


def test_errors():
    t = et.random_sheet(80, seed=0)
    with pytest.raises(CalibrationError, match="outside what the model reaches"):
        calibrate(nu2D=0.4, sheet=t)  # above the k1 -> 0 limit (~0.32)
    with pytest.raises(CalibrationError, match="at least one target"):
        calibrate(sheet=t)
    with pytest.raises(CalibrationError, match="cell_size"):
        calibrate(E=1e3, thickness=3.0, sheet=t)
    with pytest.raises(CalibrationError, match="-1, 1"):
        calibrate(nu2D=1.2, sheet=t)
    assert np.isfinite(calibrate(nu2D=0.0, sheet=t).k1_over_k3)


def test_uncertainty_of_k3_is_the_spread_of_E2D_between_sheets():
    # E2D fixes k3 in closed form: the predicted factor must be exp(std log E2D/k3) over the sheets
    t = et.random_sheet(80, seed=0)
    c = calibrate(E2D=2.0, sheet=t, seed=0, spread_sheets=3)
    E = [analysis.uniaxial_moduli(s)["E2D"] for s in [t] + [et.random_sheet(80, seed=j) for j in (1, 2, 3)]]
    assert c.uncertainty["k3"] == pytest.approx(np.exp(np.std(np.log(E), ddof=1)), rel=1e-9)
    assert c.spread["sheets"] == 4 and c.identified and c.gain["k3"]["E2D"] == pytest.approx(1.0)
    assert "x/" in c.table()


def test_poorly_determined_k1_is_flagged():
    # nu2D near its k1 -> 0 limit: k1/k3 moves by a factor ~2 between N = 400 sheets (measured 2.1,
    # studies/RESULTS.md); measured 1.30 on these N = 80 sheets. A tight max_factor must warn.
    t = et.random_sheet(80, seed=0)
    with pytest.warns(et.CalibrationWarning, match="determined only to a factor"):
        c = calibrate(nu2D=0.29, sheet=t, spread_sheets=3, max_factor=1.05)
    assert c.converged and not c.identified and not c.identifiable["k1_over_k3"]
    assert c.uncertainty["k1_over_k3"] > 1.05 and "NOT identifiable" in c.message and c.warnings
    assert c.condition == pytest.approx(1.0)  # one free ratio
    assert c.gain["k1_over_k3"]["nu2D"] < 0  # nu2D falls with k1


def test_no_spread_sheets_means_no_uncertainty():
    t = et.random_sheet(80, seed=0)
    c = calibrate(nu2D=0.1, sheet=t, spread_sheets=0)
    assert c.uncertainty == {} and c.identified and np.isfinite(c.condition)
