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
    c = calibrate(E2D=u["E2D"], nu2D=u["nu2D"], thickness=w, sheet=t)
    assert c.converged and c.free == ("k1", "k2")
    assert c.k1_over_k3 == pytest.approx(0.05 / 2.0, rel=2e-3)
    assert c.k2_over_k3 == pytest.approx(0.2 / 2.0, rel=2e-3)
    assert c.k3 == pytest.approx(2.0, rel=1e-3)
    assert c.achieved["thickness"] == pytest.approx(w, rel=2e-4)
    assert "requested" in c.table()


def test_E2D_only_is_closed_form_and_physical_units():
    t = et.random_sheet(100, seed=0)
    c = calibrate(E=1e3, thickness=10e-6, cell_size=10e-6, sheet=t, k2_over_k3=0.01)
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
