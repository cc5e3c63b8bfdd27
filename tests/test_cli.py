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


@pytest.mark.parametrize("scene", ["creep", "intercalation"])
def test_plastic_scenes_and_resume(tmp_path, scene):
    out = tmp_path / scene
    summary = json.loads(run("run", scene, "--n", 80, "--events", 6, "--json", "--out", out, check_rc=0).stdout)
    assert summary["events"] == 6 and (out / "checkpoint.npz").exists() and (out / "samples.npz").exists()
    resumed = json.loads(run("resume", out / "checkpoint.npz", "--json", check_rc=0).stdout)
    assert resumed["events"] == 6 and resumed["time_s"] == pytest.approx(summary["time_s"])


def test_resume_corrupt_checkpoint(tmp_path):
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a checkpoint")
    proc = run("resume", bad, check_rc=2)
    assert "corrupt" in proc.stderr and "Traceback" not in proc.stderr


def test_derive_check_and_bench_and_study():
    proc = run("derive", "--check", check_rc=0)
    assert "Traceback" not in proc.stderr
    proc = run("bench", "newton", "newton", "--n", "150", "--rk4-budget", "0", check_rc=0)
    assert "refactorisations" in proc.stdout


def test_study_subcommand(tmp_path):
    run("study", "fig2_uniaxial", "--", "--quick", "--out", tmp_path, check_rc=0)
    assert any(tmp_path.glob("fig2_uniaxial*.png"))
