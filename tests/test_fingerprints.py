"""Refactors keep trajectories bit for bit: Newton histories, RK4 and plastic runs
against the fingerprints stored in ``fingerprints.json`` (``fingerprint_cases.py``)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
import fingerprint_cases as cases  # noqa: E402

STORE = json.loads(cases.STORE.read_text())


@pytest.fixture(scope="module")
def now() -> dict:
    return cases.compute()


@pytest.fixture(scope="module")
def recorded() -> tuple[dict, bool]:
    """The stored cases of this platform if any (exact comparison), else the first (coarse only)."""
    key = cases.platform_key()
    for entry in STORE["platforms"]:
        if entry["key"] == key:
            return entry["cases"], True
    return STORE["platforms"][0]["cases"], False


@pytest.mark.parametrize("group", ["newton", "plastic"])
def test_counts_and_summaries_match_everywhere(now, recorded, group):
    stored, _ = recorded
    assert now[group].keys() == stored[group].keys()
    for name, case in stored[group].items():
        got = now[group][name]
        for field in case:
            if field == "digest":
                continue
            if field == "summary":
                np.testing.assert_allclose(got[field], case[field], rtol=1e-7, atol=1e-9, err_msg=name)
            else:
                assert got[field] == case[field], (name, field)


@pytest.mark.parametrize("group", ["newton", "plastic"])
def test_digests_match_bit_for_bit_on_the_recorded_platform(now, recorded, group):
    stored, exact = recorded
    if not exact:
        pytest.skip("no fingerprint recorded for this BLAS build / CPU kernel: bits may differ legitimately")
    for name, case in stored[group].items():
        assert now[group][name]["digest"] == case["digest"], name
