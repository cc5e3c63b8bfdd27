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
