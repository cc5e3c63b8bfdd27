"""Fast versions of the figure studies (studies/fig*_*.py --quick) with physics assertions.

Tolerances come from the measured values in studies/RESULTS.md (N = 150 sheets here).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "studies"))

import fig2_uniaxial  # noqa: E402
import fig3_shear  # noqa: E402
import fig4_bending  # noqa: E402


def by(rows, **match):
    return [r for r in rows if all(r[k] == v for k, v in match.items())]


def outputs_exist(out: Path, stem: str) -> None:
    for ext in ("jsonl", "csv", "png"):
        assert (out / f"{stem}_quick.{ext}").stat().st_size > 0


def test_fig2_quick(tmp_path):
    res = fig2_uniaxial.run(quick=True, out=tmp_path, workers=2, quiet=True)
    outputs_exist(tmp_path, "fig2_uniaxial")
    rows = res["rows"]
    soft = by(rows, k1=1e-3)[0]
    assert soft["E2D_mean"] == pytest.approx(1.28, abs=0.1)  # paper says ~1; measured 1.28
    assert soft["nu2D_mean"] == pytest.approx(0.29, abs=0.05)  # measured 0.315
    nus = [r["nu2D_mean"] for r in sorted(rows, key=lambda r: r["k1"])]
    assert np.all(np.diff(nus) < 0) and nus[-1] < 0
    check = res["k2_check"]
    # equilibria are converged to tol 1e-10 (force units on a soft sheet): moduli agree to ~1e-10,
    # while a real k2 dependence would show at 1e-3 or more
    assert check["solved_3d"] > 0 and check["max_dE2D"] < 1e-8 and check["max_dnu2D"] < 1e-8


def test_fig3_quick(tmp_path):
    res = fig3_shear.run(quick=True, out=tmp_path, workers=2, quiet=True)
    outputs_exist(tmp_path, "fig3_shear")
    random = by(res["rows"], lattice="random")
    control = by(res["rows"], lattice="triangular")[0]
    for r in random:  # the mean shear strain across the middle: G = E/2(1+nu) within 25% at N = 150
        assert r["ratio_middle_mean"] == pytest.approx(1.0, abs=0.25)
    soft = by(random, k1=1e-3)[0]
    # the paper's stripe measure is low by the same factor as on the isotropic lattice (0.84 vs 0.77)
    assert soft["ratio_mean"] == pytest.approx(control["ratio_mean"], rel=0.15)


def test_fig4_quick(tmp_path):
    res = fig4_bending.run(quick=True, out=tmp_path, workers=2, quiet=True)
    outputs_exist(tmp_path, "fig4_bending")
    rows = res["rows"]
    for r in rows:
        assert abs(r["nonlinearity_mean"]) < 1e-3 and r["r2_cubic_mean"] > 0.99
    for k2 in {r["k2"] for r in rows}:  # EI grows with k1 at every k2, and with k2 at every k1
        ei = [r["EI_mean"] for r in sorted(by(rows, k2=k2), key=lambda r: r["k1"])]
        assert np.all(np.diff(ei) > 0)
    for k1 in {r["k1"] for r in rows}:
        ei = [r["EI_mean"] for r in sorted(by(rows, k1=k1), key=lambda r: r["k2"])]
        assert np.all(np.diff(ei) > 0)
    assert res["exponents"]["k2 >> k1 (k1/k2 <= 1e-3)"][0] == pytest.approx(1.0, abs=0.15)  # EI ~ k1
    w = by(rows, k1=0.01, k2=0.01)[0]["w_mean"]
    assert 0.3 < w < 0.7  # measured 0.46 cell sizes: not the paper's 3 (columnar 1:3)
