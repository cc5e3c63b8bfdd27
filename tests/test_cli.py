"""The command line, end to end through subprocess: exit codes and outputs."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from equitissue import io
from equitissue.plasticity.state import read_targets

CLI = [sys.executable, "-m", "equitissue"]


def run(*args, check_rc=None):
    proc = subprocess.run([*CLI, *map(str, args)], capture_output=True, text=True, timeout=300)
    if check_rc is not None:
        assert proc.returncode == check_rc, (proc.returncode, proc.stdout, proc.stderr)
    return proc


@pytest.mark.parametrize("scene", ["uniaxial", "shear", "bending"])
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
    (("resume", "/"), "is a directory; give the checkpoint file in it"),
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


def test_clamp_and_relax_runs_the_fig5_plasticity_and_resumes(tmp_path):
    out = tmp_path / "c"
    summary = json.loads(run("run", "clamp-and-relax", "--n", 60, "--load", 2.0, "--until", 4, "--events", 500,
                             "--checkpoint-every", 5, "--json", "--out", out, check_rc=0).stdout)
    assert summary["reason"] == "until" and summary["time_s"] == 4.0 and summary["events"] > 0
    assert 0 < summary["held_force"] < 1  # the clamps hold less force once links have been remodelled
    with np.load(out / "events.npz") as ev:
        assert (ev["kind"] <= 1).sum() == summary["events"]
    resumed = json.loads(run("resume", out / "checkpoint.npz", "--json", check_rc=0).stdout)
    assert resumed["time_s"] == 4.0 and resumed["events"] == summary["events"]
    with_events = json.loads(run("run", "clamp-and-relax", "--n", 30, "--events", 7, "--json", "--out",
                                 tmp_path / "e", check_rc=0).stdout)
    assert with_events["events"] == 7 and with_events["reason"] == "events"


def test_leap_mode_from_the_command_line_resumes_and_is_refused_for_elastic_scenes(tmp_path):
    out = tmp_path / "leap"
    summary = json.loads(run("run", "clamp-and-relax", "--n", 150, "--until", 3, "--leap", 0.4, "--leap-hops", 1,
                             "--checkpoint-every", 2, "--json", "--out", out, check_rc=0).stdout)
    assert summary["reason"] == "until" and summary["events"] > summary["steps"]  # windows of several events
    resumed = json.loads(run("resume", out / "checkpoint.npz", "--json", check_rc=0).stdout)
    assert resumed["events"] == summary["events"] and resumed["steps"] == summary["steps"]
    proc = run("run", "uniaxial", "--n", 30, "--leap", 0.2, "--out", tmp_path / "u", check_rc=2)
    assert "--leap 0.2" in proc.stderr and "plastic scenes" in proc.stderr and not (tmp_path / "u").exists()
    assert "must be" in run("run", "clamp-and-relax", "--leap", -1, check_rc=2).stderr


@pytest.mark.parametrize("rule", ["end", "defer"])
def test_leap_conflicts_from_the_command_line(tmp_path, rule):
    out = tmp_path / rule
    summary = json.loads(run("run", "clamp-and-relax", "--n", 150, "--until", 3, "--leap", 0.4, "--leap-hops", 1,
                             "--leap-conflicts", rule, "--checkpoint-every", 2, "--json", "--out", out,
                             check_rc=0).stdout)
    assert summary["reason"] == "until" and summary["events"] > summary["steps"]
    assert read_targets(out / "checkpoint.npz").leap_conflicts == rule
    resumed = json.loads(run("resume", out / "checkpoint.npz", "--json", check_rc=0).stdout)
    assert resumed["events"] == summary["events"] and resumed["steps"] == summary["steps"]
    proc = run("run", "clamp-and-relax", "--n", 30, "--leap-conflicts", rule, "--out", tmp_path / "x", check_rc=2)
    assert "--leap-conflicts" in proc.stderr and "--leap EPS" in proc.stderr and not (tmp_path / "x").exists()
    assert "invalid choice" in run("run", "clamp-and-relax", "--leap", 0.2, "--leap-conflicts", "skip",
                                   check_rc=2).stderr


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


# ---------------------------------------------------------------- failure paths through the entry point
def run_in(cwd, *args, check_rc=None):
    proc = subprocess.run([*CLI, *map(str, args)], capture_output=True, text=True, timeout=120, cwd=cwd)
    if check_rc is not None:
        assert proc.returncode == check_rc, (proc.returncode, proc.stdout, proc.stderr)
    return proc


def one_line_error(proc, text):
    assert text in proc.stderr, proc.stderr
    assert "Traceback" not in proc.stderr and len(proc.stderr.strip().splitlines()) == 1


def test_plastic_run_where_no_event_can_happen_ends(tmp_path):
    proc = run("run", "intercalation", "--n", 1, "--events", 3, "--json", "--out", tmp_path, check_rc=1)
    summary = json.loads(proc.stdout)
    assert summary["reason"] == "no_events" and summary["events"] == 0 and "total rate 0" in summary["message"]


def test_rupture_exits_1_prints_json_and_saves(tmp_path):
    proc = run("run", "creep", "--n", 40, "--load", 2.5, "--events", 2000, "--json", "--out", tmp_path, check_rc=1)
    summary = json.loads(proc.stdout)
    assert summary["reason"] == "failed" and summary["events"] > 0 and "no equilibrium" in summary["error"]
    for name in ("samples.npz", "events.npz", "tissue.npz", "run.json", "checkpoint.npz"):
        assert (tmp_path / name).stat().st_size > 0
    assert io.load(tmp_path / "tissue.npz")["tissue"].n_links == summary["links"]


def test_out_that_is_a_file_or_cannot_be_created(tmp_path):
    afile = tmp_path / "afile"
    afile.write_text("x")
    one_line_error(run("run", "uniaxial", "--n", 50, "--out", afile, check_rc=2), "is not a directory")
    one_line_error(run("run", "uniaxial", "--n", 50, "--out", afile / "sub", check_rc=2), "cannot create")
    proc = run("run", "uniaxial", "--n", 50, "--out", afile, "--json", check_rc=2)
    failed = json.loads(proc.stdout)
    assert failed["error"] and failed["converged"] is None and failed["reason"] == "error"


@pytest.mark.parametrize("args, text", [
    (("run", "uniaxial", "--seed", "-1"), "integer >= 0"),
    (("run", "uniaxial", "--tol", "inf"), "finite number > 0"),
    (("run", "uniaxial", "--k3", "0"), "finite number > 0"),
    (("run", "uniaxial", "--n", "1"), "no links"),
    (("run", "creep", "--n", "1"), "no links"),
])
def test_more_bad_input_one_line(args, text, tmp_path):
    one_line_error(run(*args, "--out", tmp_path, check_rc=2), text)


@pytest.fixture(scope="module")
def plastic_out(tmp_path_factory):
    out = tmp_path_factory.mktemp("plastic") / "run"
    run("run", "intercalation", "--n", 40, "--events", 3, "--out", out, "--quiet", check_rc=0)
    return out


def test_resume_of_a_checkpoint_missing_a_field(plastic_out, tmp_path):
    from equitissue.io.checkpoint import load_checkpoint, save_checkpoint

    arrays, meta = load_checkpoint(plastic_out / "checkpoint.npz")
    del meta["counters"]
    save_checkpoint(tmp_path / "ck.npz", arrays, meta)
    one_line_error(run("resume", tmp_path / "ck.npz", check_rc=2), "missing field 'counters'")


def test_resume_from_another_directory_writes_where_the_run_did(tmp_path):
    here, elsewhere = tmp_path / "here", tmp_path / "elsewhere"
    here.mkdir()
    elsewhere.mkdir()
    run_in(here, "run", "intercalation", "--n", 40, "--events", 2, "--out", "rel", check_rc=0)
    (here / "rel" / "run.json").unlink()
    summary = json.loads(run_in(elsewhere, "resume", here / "rel" / "checkpoint.npz", "--json", check_rc=0).stdout)
    assert (here / "rel" / "run.json").exists() and not any(elsewhere.iterdir())
    assert summary["out"] == str(here / "rel")


def test_default_out_is_per_scene_and_quiet_after_the_subcommand(tmp_path):
    for scene in ("uniaxial", "shear"):
        proc = run_in(tmp_path, "run", scene, "--n", 50, "--quiet", check_rc=0)
        assert proc.stdout.startswith(f"{scene}: N=50") and f"results/{scene}" in proc.stdout  # summary kept
        assert (tmp_path / "results" / scene / "equilibrium.npz").exists()


def test_json_keys_are_the_same_for_every_scene_of_a_kind(tmp_path):
    free, bent = (json.loads(run("run", scene, "--n", 50, "--json", "--out", tmp_path / scene, check_rc=0).stdout)
                  for scene in ("uniaxial", "bending"))
    failed = json.loads(run("run", "shear", "--n", 50, "--tol", 1e-30, "--json", "--out", tmp_path / "f",
                            check_rc=1).stdout)
    assert set(free) == set(bent) == set(failed)
    assert free["max_reaction"] is None and bent["max_reaction"] > 0  # a free sample: null, not missing


@pytest.mark.parametrize("args, words", [
    (("run",), ("uniaxial", "clamp-and-relax", "creep", "intercalation", "cholmod", "superlu", "F0 = k3 d0",
                "results/<scene>", "cell sizes")),
    (("study",), ("fig2_uniaxial", "fig8_autocorrelation", "--quick")),
    (("bench",), ("newton", "plasticity")),
    (("resume",), ("checkpoint.npz", "--json")),
    (("derive",), ("--check",)),
    (("info",), ("--json",)),
])
def test_every_subcommand_help_lists_its_choices(args, words):
    text = " ".join(run(*args, "--help", check_rc=0).stdout.split())
    for word in words:
        assert word in text, (args, word)


def test_bench_newton_default_is_quick():
    proc = run("bench", "newton", "--quiet", "--n", 300, "--rk4-budget", 0, check_rc=0)  # --quiet: ours
    assert "[kernels]" in proc.stdout and "[newton]" in proc.stdout and "[large]" not in proc.stdout
    assert "equitissue bench newton all --rk4-budget 1800" in proc.stdout


def test_resume_across_versions_says_so_in_one_line(plastic_out, tmp_path):
    from equitissue.io.checkpoint import load_checkpoint, save_checkpoint

    arrays, meta = load_checkpoint(plastic_out / "checkpoint.npz")
    meta["equitissue"] = "0.0.1"
    meta["targets"]["out"] = str(tmp_path / "out")
    save_checkpoint(tmp_path / "ck.npz", arrays, meta)
    proc = run("resume", tmp_path / "ck.npz", check_rc=0)
    assert proc.stderr.startswith("warning: ") and "written by equitissue 0.0.1" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and (tmp_path / "out" / "run.json").exists()


def test_a_write_failure_is_one_line_not_a_traceback(tmp_path, monkeypatch, capsys):
    """A disk that fills up mid-run (simulated in-process: as root, permissions cannot make it fail)."""
    from equitissue import cli

    def full(*args, **kwargs):
        raise OSError(28, "No space left on device", str(tmp_path / "equilibrium.npz"))

    import warnings

    monkeypatch.setattr(warnings, "formatwarning", warnings.formatwarning)  # main() sets its own; restored after
    monkeypatch.setattr(io, "save", full)
    assert cli.main(["run", "uniaxial", "--n", "30", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "No space left on device" in err and "equilibrium.npz" in err and len(err.strip().splitlines()) == 1
