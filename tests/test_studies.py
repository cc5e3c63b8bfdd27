"""Quick modes of every figure study (studies/fig*_*.py --quick), with physics assertions.

Each quick run writes into ``RESULTS/quick/<script>/`` with ``RESULTS`` pointed at a
temporary folder; the tests check its outputs and that the full-run folder
``RESULTS/<script>/`` is not touched. Tolerances come from the measured values in
studies/RESULTS.md (N = 150 sheets for Figs. 2-4) or from the quick runs themselves
(N = 80-100 sheets, seconds of simulated time for Figs. 5-8), with margin.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

STUDIES = Path(__file__).resolve().parents[1] / "studies"
sys.path.insert(0, str(STUDIES))

import buckling  # noqa: E402
import calibration_seeds  # noqa: E402
import common  # noqa: E402
import demo  # noqa: E402
import fig2_uniaxial  # noqa: E402
import fig3_shear  # noqa: E402
import fig4_bending  # noqa: E402
import fig5_relaxation  # noqa: E402
import fig6_creep  # noqa: E402
import fig7_convergent_extension  # noqa: E402
import fig8_autocorrelation  # noqa: E402
import fold  # noqa: E402
import growth  # noqa: E402
import leap  # noqa: E402
import wrinkling  # noqa: E402


@pytest.fixture
def results(tmp_path, monkeypatch) -> Path:
    """A fresh results root for the studies' default folders."""
    monkeypatch.setattr(common, "RESULTS", tmp_path)
    return tmp_path


def by(rows, **match):
    return [r for r in rows if all(r[k] == v for k, v in match.items())]


def check_outputs(res: dict, results: Path, name: str, expected: tuple[str, ...]) -> None:
    """Quick outputs exist, are non-empty, lie in the quick folder; the full-run folder is untouched."""
    quick = results / "quick" / name
    assert res["out"] == quick or res["out"].parent == quick
    names = {p.name for p in res["files"]}
    assert set(expected) | {f"{name}.png"} <= names
    for p in res["files"]:
        assert p.parent == res["out"] and p.stat().st_size > 0
    assert not (results / name).exists()


def test_quick_never_writes_the_full_run_folder(results):
    assert common.output_dir("fig2_uniaxial", False) == results / "fig2_uniaxial"
    assert common.output_dir("fig2_uniaxial", True) == results / "quick" / "fig2_uniaxial"
    with pytest.raises(ValueError, match="overwrite"):
        common.output_dir("fig5_relaxation", True, results / "fig5_relaxation")


def test_fig2_quick(results):
    res = fig2_uniaxial.run(quick=True, workers=2, quiet=True)
    check_outputs(res, results, "fig2_uniaxial", ("runs.jsonl", "runs.csv", "summary.csv", "k2_check.csv",
                                                  "lattice.csv", "size.csv"))
    rows = res["rows"]
    soft = by(rows, k1=1e-3)[0]
    # the paper's load range strains a soft sheet beyond the linear regime: secant above tangent
    # (measured 1.138 at N = 150, 1.077 at N = 400, 1.050 at N = 1100)
    assert soft["secant_over_tangent_mean"] > 1.05
    lattice = res["lattice"][0]  # the affine gauge's bias on the lattice is the width convention
    assert lattice["E2D_affine_bias"] == pytest.approx(lattice["width_convention"] - 1, abs=3e-3)
    assert abs(lattice["nu2D_affine_minus_exact"]) < 5e-3
    assert soft["E2D_mean"] == pytest.approx(1.28, abs=0.1)  # paper says ~1; measured 1.28
    assert soft["nu2D_mean"] == pytest.approx(0.29, abs=0.05)  # measured 0.315
    nus = [r["nu2D_mean"] for r in sorted(rows, key=lambda r: r["k1"])]
    assert np.all(np.diff(nus) < 0) and nus[-1] < 0
    check = res["k2_check"]
    # equilibria are converged to tol 1e-10 (force units on a soft sheet): moduli agree to ~1e-10,
    # while a real k2 dependence would show at 1e-3 or more
    assert check["solved_3d"] > 0 and check["max_dE2D"] < 1e-8 and check["max_dnu2D"] < 1e-8


def test_fig3_quick(results):
    res = fig3_shear.run(quick=True, workers=2, quiet=True)
    check_outputs(res, results, "fig3_shear", ("runs.jsonl", "runs.csv", "summary.csv"))
    random = by(res["rows"], lattice="random")
    control = by(res["rows"], lattice="triangular")[0]
    for r in random:  # the mean shear strain across the middle: G = E/2(1+nu) within 25% at N = 150
        assert r["ratio_middle_mean"] == pytest.approx(1.0, abs=0.25)
    soft = by(random, k1=1e-3)[0]
    # tangent values: the affine gauge reads 0.85 of E/2(1+nu) on random sheets and the lattice alike
    # (measured 0.855 and 0.793 at N = 150; free ends make the shear stress non-uniform)
    assert soft["ratio_affine_mean"] == pytest.approx(control["ratio_affine_mean"], rel=0.15)
    assert soft["G2D_middle_secant_over_tangent_mean"] > 1.1  # secant stiffer (measured 1.45): shear strain 0.5
    # the paper's stripe measure is low by the same factor as on the isotropic lattice (0.84 vs 0.77)
    assert soft["ratio_mean"] == pytest.approx(control["ratio_mean"], rel=0.15)


def test_fig4_quick(results):
    res = fig4_bending.run(quick=True, workers=2, quiet=True)
    check_outputs(res, results, "fig4_bending", ("runs.jsonl", "runs.csv", "summary.csv", "exponents.csv"))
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
    for r in rows:  # the tangent E2D is smaller, so w from it larger (measured by 4-8% at N = 150)
        assert r["w_linear_mean"] > r["w_mean"]


def test_calibration_seeds_quick(results):
    res = calibration_seeds.run(quick=True, workers=2, quiet=True)
    check_outputs(res, results, "calibration_seeds", ("runs.jsonl", "runs.csv", "summary.csv"))
    for r in res["rows"]:
        assert r["converged"]
        for key in calibration_seeds.PARAMETERS:
            if f"{key}_measured_factor" in r:  # predicted and measured spread agree within a factor 3 in
                # (factor - 1); measured at N = 120, 3 seeds: 1.387 vs 1.679 (k1/k3), 1.041 vs 1.038 (k3)
                m, p = r[f"{key}_measured_factor"] - 1, r[f"{key}_predicted_factor"] - 1
                assert p / 3 < m < 3 * p


def held_at_end(series: list[dict], load: str, f_star: float) -> float:
    return [r for r in series if r["load"] == load and r["f_star"] == f_star][-1]["held_mean"]


def test_fig5_quick(results):
    res = fig5_relaxation.run(quick=True, workers=2, quiet=True)
    check_outputs(res, results, "fig5_relaxation", ("runs.jsonl", "runs.csv", "series.csv", "summary.csv"))
    rows, series = res["rows"], res["series"]
    assert all(r["runs"] == 2 and r["stopped"] == 0 for r in rows)
    assert by(rows, load="link_F0")[0]["longitudinal_force"] == pytest.approx(1.0, abs=0.05)  # calibrated
    held = {fs: held_at_end(series, "fig2", fs) for fs in fig5_relaxation.F_STARS}
    # at 3.2 F0 the held force decays (measured to 0.29, 0.44, 0.55 of its start in 10 s), more slowly
    # for a larger F* (removal rate A exp(F/F*)), and the link lengths become more isotropic
    assert max(held.values()) < 0.8
    assert held[0.2] < held[1 / 3] < held[0.5]
    for r in by(rows, load="fig2"):
        assert r["isotropy_end"] < r["isotropy_start"] - 0.03
    for fs in fig5_relaxation.F_STARS:  # at link_F0 (25 F0 here) the sample tears within a second
        assert held_at_end(series, "link_F0", fs) < held[fs] - 0.2


def test_fig6_quick(results):
    res = fig6_creep.run(quick=True, workers=2, quiet=True)
    check_outputs(res, results, "fig6_creep", ("runs.jsonl", "runs.csv", "series.csv", "summary.csv"))
    rows = res["rows"]
    for r in rows:  # creep: the strain grows under the constant load
        assert r["rate_early_mean"] > 0 and r["final_strain_mean"] > r["strain0"] + 0.05
    for fs in fig6_creep.F_STARS:  # more strain under twice the load (measured 0.49-0.83 vs 0.24-0.28)
        full, half = by(rows, load="fig2", f_star=fs)[0], by(rows, load="fig2_half", f_star=fs)[0]
        assert full["final_strain_mean"] > half["final_strain_mean"] + 0.1
    assert by(rows, load="fig2", f_star=0.2)[0]["ruptured"] >= 1  # measured: both runs tear by 7 s


def test_fig7_quick(results):
    res = fig7_convergent_extension.main(["--quick", "--workers", "2"])
    check_outputs(res, results, "fig7_convergent_extension", ("runs.jsonl", "runs.csv", "summary.csv"))
    short, long = sorted(res["rows"], key=lambda r: r["events"])
    # convergent extension: contraction along p, extension across (measured -0.078 vs +0.056 after 300
    # events), growing with the number of events, and links along p enriched
    assert long["strain_along_p_mean"] < -0.03 and long["strain_along_p_mean"] < long["strain_across_p_mean"]
    assert long["strain_along_p_mean"] < short["strain_along_p_mean"]
    for r in res["rows"]:
        assert r["links_along_fraction_end_mean"] > r["links_along_fraction_start_mean"]


def test_fig8_quick(results):
    res = fig8_autocorrelation.main(["--quick"])
    assert res["out"] == results / "quick" / "fig8_autocorrelation" / "spread0.05"
    check_outputs(res, results, "fig8_autocorrelation", ("ct.csv", "cr.csv", "summary.csv"))
    assert (res["out"] / "run" / "samples.npz").exists() and (res["out"] / "checkpoint.npz").exists()
    for r in res["rows"]:
        assert r["centroid_speed"] < 1e-6 * r["speed_rms"]  # rigid drift removed
        # correlation time of overlapping displacement windows: 0.64-0.66 Delta t measured
        assert 0.3 * r["delta_t"] < r["tau_v"] < r["delta_t"]
        # movements correlated over neighbours (measured C_r(v, r = 1) = 0.38-0.46), much less at r = 10
        assert r["Cr_v_at_r1"] > 0.2 and abs(r["Cr_v_at_r10"]) < 0.5 * r["Cr_v_at_r1"]


@pytest.mark.parametrize("conflicts", ["end", "defer"])
def test_leap_quick(results, conflicts):
    res = leap.main(["--quick"] + (["--defer"] if conflicts == "defer" else []))
    check_outputs(res, results, "leap", ("runs.csv", "summary.csv"))
    rows = res["rows"]
    for scene in ("fig8", "fig5"):
        exact = by(rows, scene=scene, eps="exact")[0]
        leaped = by(rows, scene=scene, eps=0.5, conflicts=conflicts)[0]
        assert exact["events_per_equilibrium"] <= 1.0 < 1.3 < leaped["events_per_equilibrium"]
        # same event rate (measured 67 exact, 72 leap per 10 s run on Fig. 8): no events lost or doubled
        assert abs(leaped["events_per_run"] - exact["events_per_run"]) < 0.5 * exact["events_per_run"]
    for r in by(rows, scene="fig8"):
        assert math.isfinite(r["mean"]) and math.isfinite(r["se"])


def test_leap_stale_bench_quick(results):
    rows = leap.main(["--quick", "--stale-bench", "300", "--repeat", "1", "--until8", "1"])
    plain, stale = by(rows, stale_steps=False)[0], by(rows, stale_steps=True)[0]
    assert plain["stale_steps_per_window"] == 0 < stale["stale_steps_per_window"]
    assert plain["windows"] == stale["windows"] > 10 and plain["runs"] == stale["runs"] == 1
    assert stale["factorizations_per_window"] <= plain["factorizations_per_window"]
    assert 0 < stale["ms_per_window_min"] <= stale["ms_per_window_median"] <= stale["ms_per_window_max"]
    assert not (results / "leap").exists()  # reads nothing of, and writes nothing to, the full run's folder
    with pytest.raises(FileNotFoundError, match="--big 300 --defer"):
        leap.main(["--stale-bench", "300", "--repeat", "1"])


def test_demo(tmp_path):
    out = tmp_path / "demo.png"
    demo.main(["--n", "100", "--out", str(out)])
    assert out.stat().st_size > 0


def test_bench_globalization_quick(results):
    import bench_globalization

    rows = bench_globalization.main(["--quick"])
    assert (results / "quick" / "bench_globalization" / "globalization.csv").exists()
    assert not (results / "bench_globalization").exists()
    for row in rows:
        assert row["converged"] and row["stable"], row
    shear = {r["method"]: r for r in rows if r["scene"] == "shear"}
    # the indefinite shear: the trust region needs fewer iterations and factorisations than the projected steps
    assert shear["trust-region"]["iterations"] < shear["line-search"]["iterations"]
    assert shear["trust-region"]["factorizations"] < shear["line-search"]["factorizations"]


def test_bench_work_precision_quick(results):
    import bench_work_precision as wp

    rows = wp.main(["--quick", "--scenes", "ab", "--methods", "newton-cholmod,rk4,l-bfgs", "--budget", "1"])
    out = results / "quick" / "bench_work_precision"
    assert {p.name for p in out.iterdir()} == {"work_precision.csv", "work_precision_a.png", "work_precision_b.png"}
    assert not (results / "work_precision.csv").exists()  # the full run's file is untouched
    assert len(rows) == 2 * 3 * len(wp.TOLS)
    for scene in "ab":
        newton = {r["tol"]: r for r in rows if r["scene"] == scene and r["method"] == "newton-cholmod"}
        assert all(r["reached"] for r in newton.values())  # Newton reaches every tolerance within the budget
        assert newton[1e-12]["error"] < 1e-8 < newton[1e-2]["error"]  # and its error follows the tolerance down
    for r in rows:
        assert r["reached"] == (r["residual"] <= r["tol"])  # a hit is a residual at or below its tolerance


def test_bench_openmp_quick(results):
    import bench_openmp

    (row,) = bench_openmp.main(["--quick"])
    assert (results / "quick" / "bench_openmp" / "openmp.csv").exists()
    assert not (results / "bench_openmp").exists()
    assert row["limited_thread_limit"] == 1 and row["unlimited_thread_limit"] == 64
    assert row["same_bits"]  # the teams do not change a factorisation's rounding
    # without the limit every OpenMP region wakes a second thread; with it none does
    assert row["limited_switches"] < 1 < row["unlimited_switches"]
    assert 0 < row["limited_min_ms"] <= row["limited_median_ms"] <= row["limited_max_ms"]


def test_bench_ordering_quick(results):
    import bench_ordering

    rows = {r["ordering"]: r for r in bench_ordering.main(["--quick"])}
    assert (results / "quick" / "bench_ordering" / "ordering.csv").exists()
    assert not (results / "bench_ordering").exists()
    assert set(rows) == {"cholmod", "block-amd", "block-metis"}
    for r in rows.values():  # every ordering solves the same system
        assert r["residual"] < 1e-12 and r["nnz_L"] > 0  # backward error
        assert 0 < r["refactor_ms_min"] <= r["refactor_ms_median"] <= r["refactor_ms_max"]
    assert rows["cholmod"]["refactor_ms_ratio"] == 1.0


def test_buckling_quick(results):
    res = buckling.run(quick=True, workers=2, quiet=True)
    check_outputs(res, results, "buckling", ("runs.jsonl", "runs.csv", "summary.csv"))
    rows = {r["clamped"]: r for r in res["rows"]}
    clamped, free = rows[True], rows[False]
    # N = 100: the continuation's critical strain is 0.76 of Euler's clamped load from the measured EI, E2D
    # (free span 8 cells: one link length more would give (8/9)^2 = 0.79) and 1.45 of the pinned one for
    # free-rotating stripes, which are held over their width, so between pinned and clamped
    assert 0.6 < clamped["ratio_clamped_mean"] < 1.0
    assert free["ratio_pinned_mean"] > 1.0 and free["ratio_clamped_mean"] < 1.0
    assert clamped["s_c_mean"] > free["s_c_mean"]
    for r in (clamped, free):  # square-root law near threshold (measured 0.48, 0.49); one bump
        assert r["amp_exponent_mean"] == pytest.approx(0.5, abs=0.05)
        assert r["half_waves_mean"] == 1.0
    for rec in res["records"]:
        assert rec["result"]["branch_stable"]  # supercritical: the buckled branch is a minimum


def test_growth_quick(results):
    res = growth.run(quick=True, workers=2, quiet=True)
    check_outputs(res, results, "growth", ("runs.jsonl", "runs.csv", "series.csv", "summary.csv",
                                           "growth_series.pvd", "growth_series_00000.vtu"))
    rows = {(r["mode"], r["phase"]): r for r in res["rows"]}
    start = {s["mode"]: s for s in res["series"] if s["time"] == 0.0}
    for mode in ("plastic", "elastic"):
        grown = rows[mode, "grown"]
        # only the patch divides: the patch grows, the rest of the sheet keeps its cells
        assert grown["n_patch_mean"] > start[mode]["n_patch"] + 10
        assert grown["n_cells_mean"] - grown["n_patch_mean"] == start[mode]["n_cells"] - start[mode]["n_patch"]
    plastic, elastic = rows["plastic", "relaxed"], rows["elastic", "relaxed"]
    # growth stores elastic energy; the link events relax much of it (measured 0.285 against 0.748 F0 d0
    # at 40 s, with 34 and 31 patch cells; the no-division control of the full run: studies/RESULTS.md)
    assert elastic["energy_mean"] > 1.5 * plastic["energy_mean"]


def test_wrinkling_quick(results):
    res = wrinkling.run(quick=True, workers=1, quiet=True)
    check_outputs(res, results, "wrinkling", ("runs.jsonl", "runs.csv", "summary.csv", "modes.csv"))
    rows = {r["sheet"]: r for r in res["rows"]}
    # random sheet, seed 0, k1 = 1e-3: the planar state first loses stability to a mode of a few particles
    # at a free edge (measured: s = 0.0234, participation 0.009, 69% of the mode within 1.5 cells of an edge)
    random = rows["random"]
    assert 0.0 < random["s_first_mean"] < 0.04 and random["first_is_edge_mean"] == 1.0
    assert random["first_participation_mean"] < 0.05
    # the disorder-free lattice (k1 = 1e-5): a bulk zigzag in the middle of the strip, rows alternating
    # in z, i.e. a wavelength of two row spacings, sqrt(3) cell sizes (measured 1.733 by the structure factor)
    lattice = rows["lattice"]
    assert lattice["first_edge_weight_mean"] < 0.1 and lattice["bulk_participation_mean"] > 0.05
    assert lattice["wavelength_fft_mean"] == pytest.approx(np.sqrt(3.0), rel=0.05)
    assert lattice["s_bulk_mean"] == pytest.approx(lattice["s_first_mean"])


def test_fold_quick(results):
    res = fold.run(quick=True, workers=1, quiet=True)
    check_outputs(res, results, "fold", ("runs.jsonl", "runs.csv", "summary.csv", "path_bilayer_seed0.npz",
                                         "fold.pvd"))
    rows = {r["kind"]: r for r in res["rows"]}
    bilayer, single = rows["bilayer"], rows["single_shrink"]
    # shrinking the apical links of a stripe bends the bilayer towards its apical side, stably;
    # measured on the 2 x 100 bilayer: 8.3 degrees at s = 0.2
    assert bilayer["angle_end_mean"] > 5.0 and bilayer["stable_fraction_mean"] == 1.0
    assert single["angle_end_mean"] == pytest.approx(0.0, abs=1e-6)  # a single layer stays planar by symmetry
    vtus = list((results / "quick" / "fold").glob("fold_*.vtu"))
    assert len(vtus) == bilayer["points_mean"]  # one ParaView frame per point of the path


@pytest.mark.parametrize("argv, named", [(["--budget", "0"], "--budget"), (["--budget", "nan"], "--budget"),
                                         (["--scenes", "az"], "no scene z"), (["--scenes", ""], "--scenes"),
                                         (["--methods", "newton-cholmod,euler"], "no method euler")])
def test_bench_work_precision_rejects_bad_arguments_before_any_run(argv, named, results, capsys):
    import bench_work_precision as wp

    with pytest.raises(SystemExit) as stop:
        wp.main(["--quick", *argv])
    assert stop.value.code == 2
    assert named in capsys.readouterr().err
    assert not any(results.iterdir())  # stopped before any folder or file was made


#: Every numeric option of the studies, with a value its type rejects.
BAD_OPTIONS = [
    ("bench_build", "--seed", "-1"), ("bench_globalization", "--repeat", "0"), ("bench_newton", "--n", "0"),
    ("bench_newton", "--rk4-budget", "inf"), ("bench_openmp", "--repeat", "0"), ("bench_ordering", "--repeat", "0"),
    ("bench_threads", "--repeat", "-2"), ("bench_plasticity", "--runs", "0"), ("bench_plasticity", "--tol", "0"),
    ("bench_work_precision", "--budget", "nan"), ("buckling", "--runs", "0"), ("buckling", "--profile", "-1"),
    ("fig2_uniaxial", "--workers", "0"), ("demo", "--n", "0"), ("demo", "--seed", "-3"),
    ("fig5_local", "--seeds", "0"), ("fig5_local", "--until", "-60"), ("fig5_local", "--tol", "0"),
    ("fig5_relaxation", "--n", "-5"), ("fig5_relaxation", "--seeds", "0"), ("fig6_creep", "--n", "0"),
    ("fig6_creep", "--seeds", "0"), ("growth", "--n", "0"), ("growth", "--seeds", "0"),
    ("fig7_convergent_extension", "--n", "0"), ("fig7_convergent_extension", "--seeds", "0"),
    ("fig7_convergent_extension", "--long", "0"), ("fig8_autocorrelation", "--until", "-5"),
    ("fig8_autocorrelation", "--spread", "-0.1"), ("fig8_autocorrelation", "--n", "0"), ("leap", "--n", "0"),
    ("leap", "--seeds", "0"), ("leap", "--until8", "0"), ("leap", "--until5", "-1"), ("leap", "--eps", "-1"),
    ("leap", "--hops", "-1"), ("leap", "--big", "0"), ("leap", "--stale-bench", "0"), ("leap", "--repeat", "0"),
]


@pytest.mark.parametrize("study, option, value", BAD_OPTIONS)
def test_studies_reject_bad_numbers_before_any_work(study, option, value, results, capsys):
    """A bad number stops the study with a usage error (exit 2) that names the option; nothing is written."""
    module = __import__(study)
    with pytest.raises(SystemExit) as stop:
        module.main(["--quick", option, value] if study not in ("bench_build", "demo") else [option, value])
    assert stop.value.code == 2
    assert f"argument {option}" in capsys.readouterr().err
    assert not any(results.iterdir())
