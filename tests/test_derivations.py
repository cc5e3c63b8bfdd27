"""The generated files are up to date, and the symbolic proofs hold."""

from __future__ import annotations

from pathlib import Path

import pytest
import sympy as sp

from derivations import generate, model, proofs

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def rendered():
    return generate.render()


def test_render_covers_the_kernel_package(rendered):
    kernels = sorted(p.name for p in (ROOT / "equitissue" / "mechanics" / "kernels").glob("*.py"))
    assert kernels == ["__init__.py", "planar.py", "spatial.py"]
    for name in kernels:
        assert f"equitissue/mechanics/kernels/{name}" in rendered


def test_committed_files_are_regenerated_byte_identical(rendered):
    for rel, text in rendered.items():
        path = ROOT / rel
        assert path.exists(), f"{rel} missing: run `python -m derivations`"
        on_disk = path.read_bytes()
        assert on_disk == text.encode("utf-8"), f"{rel} is stale or hand-edited: run `python -m derivations`"


def test_generated_header(rendered):
    for rel, text in rendered.items():
        if rel.endswith(".py"):
            head = text.splitlines()[:3]
            assert "DO NOT EDIT" in head[0]
            assert "python -m derivations" in head[2]


def test_render_is_deterministic(rendered):
    assert generate.render() == rendered


def test_proofs_hold():
    names = [name for name, _ in proofs.run_all()]
    assert names == [p.name for p in proofs.PROOFS]
    assert {"forces_torques", "balance", "kernel_hessian", "paper_components", "planar"} <= set(names)


def test_zero_tests_can_fail():
    d = model.D3
    norm = sp.sqrt(model.dot(d, d))
    assert proofs.zero_mod_norm(d[0] / norm - d[0] * norm / model.dot(d, d), d)
    assert not proofs.zero_mod_norm(d[0] / norm - d[0] / norm**3, d)
    assert not proofs.zero_mod_norm(proofs.RHO + norm, d)
    u, nA, cons, gens = proofs._unit_setup()
    assert proofs.zero_mod_ideal(model.dot(u, u) * model.K1 - model.K1, cons, gens)
    assert not proofs.zero_mod_ideal(u[0] ** 2 - 1, cons, gens)


def test_paper_printed_sign_is_wrong():
    """The printed eqs Fperp1/Fperp2 do not give the coordinate-free force (n_A perp u)."""
    P = proofs._paper_parts()
    diff = (P["F_paper"] - P["F_cf"]) * model.R
    assert not all(proofs.zero_mod_ideal(x, P["cons"], P["gens"]) for x in diff)
    corr = (P["F_corr"] - P["F_cf"]) * model.R
    assert all(proofs.zero_mod_ideal(x, P["cons"], P["gens"]) for x in corr)
