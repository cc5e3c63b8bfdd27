"""The command line, end to end through subprocess: exit codes and outputs."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from equitissue import io

CLI = [sys.executable, "-m", "equitissue"]


def run(*args, check_rc=None):
    proc = subprocess.run([*CLI, *map(str, args)], capture_output=True, text=True, timeout=300)
    if check_rc is not None:
        assert proc.returncode == check_rc, (proc.returncode, proc.stdout, proc.stderr)
    return proc


@pytest.mark.parametrize("scene", ["uniaxial", "shear", "bending", "clamp-and-relax"])
def test_run_scene_writes_results(tmp_path, scene):
    out = tmp_path / scene
    proc = run("run", scene, "--n", 60, "--k1", 0.1, "--json", "--out", out, check_rc=0)
    summary = json.loads(proc.stdout)
    assert summary["converged"] and summary["residual"] <= 1e-10 and summary["n"] == 60
    saved = io.load(out / "equilibrium.npz")
    assert saved["meta"]["result"]["converged"] and saved["tissue"].n_particles == 60
    assert (out / "equilibrium.vtu").stat().st_size > 0 and (out / "equilibrium.png").stat().st_size > 0


def test_non_convergence_exit_code(tmp_path):
    proc = run("run", "uniaxial", "--n", 60, "--tol", 1e-30, "--json", "--out", tmp_path, check_rc=1)
    assert json.loads(proc.stdout)["converged"] is False


@pytest.mark.parametrize("args, text", [
    (("run", "nonsense"), "unknown scene"),
    (("run", "uniaxial", "--n", "-4"), "positive integer"),
    (("run", "uniaxial", "--k1", "nan"), "finite number"),
    (("resume", "/nonexistent/checkpoint.npz"), "no such file"),
    (("study", "no_such_study"), "available"),
    (("frobnicate",), "invalid choice"),
])
def test_bad_input_one_line_exit_2(args, text):
    proc = run(*args, check_rc=2)
    assert text in proc.stderr
    assert "Traceback" not in proc.stderr and len(proc.stderr.strip().splitlines()) == 1


def test_info_json():
    info = json.loads(run("info", "--json", check_rc=0).stdout)
    assert info["linear_solvers"]["superlu"] == "available"
    assert info["versions"]["numpy"]


def test_help_explains_options_with_units():
    text = run("run", "--help", check_rc=0).stdout
    for option in ("--n", "--k1", "--load", "--tol", "--solver", "--out", "--json"):
        assert option in text
    assert "F0 = k3 d0" in text
