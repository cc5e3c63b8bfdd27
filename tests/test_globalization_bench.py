"""The case filter of the globalisation benchmark (studies/bench_globalization.py)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "studies"))

import bench_globalization  # noqa: E402


def test_cases_filter_keeps_only_the_named_scenes():
    every = bench_globalization.cases(quick=False)
    assert bench_globalization.select(every, None) == every
    plate = bench_globalization.select(every, "plate_bending")
    assert plate and all(row["scene"] == "plate_bending" for row in plate)
    both = bench_globalization.select(every, "shear, uniaxial")
    assert {row["scene"] for row in both} == {"shear", "uniaxial"}
    assert len(plate) + len(both) == len(every)


def test_cases_filter_names_an_unknown_scene():
    with pytest.raises(ValueError, match="twist"):
        bench_globalization.select(bench_globalization.cases(quick=False), "shear,twist")


def test_fold_quick_finds_the_limit_point_of_the_shear_and_newton_beyond_it(tmp_path):
    row = bench_globalization.main(["--fold", "--quick", "--out", str(tmp_path)])[0]
    assert (tmp_path / "fold.json").exists()
    assert 0.0 < row["limit"] < 8.0 and row["converged_at_limit"] and row["stable_at_limit"]
    # near a limit point the lowest eigenvalue of the Hessian is close to zero, and the mode is local
    assert 0.0 < row["lowest_eigenvalue"] < 1e-2 and row["participation"] < row["n"] / 4
    # past the limit point the branch from the start has no equilibrium: the increments land on another one
    assert row["beyond"] > row["limit"] and row["converged_beyond"] and row["stable_beyond"]


def test_path_quick_follows_tension_and_stops_at_the_snap(tmp_path):
    rows = bench_globalization.main(["--path", "--quick", "--out", str(tmp_path)])
    assert (tmp_path / "path.csv").exists()
    tension, snap = rows
    assert tension["path_converged"] and tension["path_end_f0"] == 1.0 and not tension["direct_flagged"]
    assert not snap["path_converged"] and snap["path_reason"] == "DIVERGED_UNSTABLE_PATH"
    assert 1.0 < snap["path_end_f0"] < 2.0 and snap["direct_converged"] and snap["direct_flagged"]
