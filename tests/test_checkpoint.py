"""Checkpoints: atomic writes, verification, and bit-identical resume after a real SIGKILL."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from equitissue import Tissue
from equitissue.io.checkpoint import CheckpointError, load_checkpoint, previous_path, save_checkpoint
from equitissue.plasticity import Plasticity
from equitissue.plasticity.state import FORMAT

HERE = Path(__file__).parent
sys.path.insert(0, str(HERE))
import plasticity_worker as worker  # noqa: E402

TISSUE = Tissue.FIELDS


def assert_same_run(a, b) -> None:
    """Every array of two runs equal bit for bit (except wall-clock times)."""
    assert a.time == b.time and a.n_events == b.n_events and a.n_steps == b.n_steps
    assert a.samples.keys() == b.samples.keys()
    for k in a.samples:
        assert np.array_equal(a.samples[k], b.samples[k], equal_nan=True), k
    for k in a.events:
        if k != "wall":
            assert np.array_equal(a.events[k], b.events[k], equal_nan=True), k
    for k in TISSUE:
        assert np.array_equal(getattr(a.tissue, k), getattr(b.tissue, k)), k


# --------------------------------------------------------------------- files
def test_roundtrip_and_previous_generation(tmp_path):
    path = tmp_path / "ck.npz"
    save_checkpoint(path, {"x": np.arange(5.0)}, {"step": 1, "big": 2**100})
    save_checkpoint(path, {"x": np.arange(6.0)}, {"step": 2, "big": 2**100})
    arrays, meta = load_checkpoint(path)
    assert meta == {"step": 2, "big": 2**100} and np.array_equal(arrays["x"], np.arange(6.0))
    prev, meta_prev = load_checkpoint(previous_path(path))
    assert meta_prev["step"] == 1 and len(prev["x"]) == 5
    assert not list(tmp_path.glob("*.tmp"))


@pytest.mark.parametrize("damage", ["truncate", "flip"])
def test_corrupt_checkpoint_is_a_clear_error_and_previous_is_kept(tmp_path, damage):
    path = tmp_path / "ck.npz"
    save_checkpoint(path, {"x": np.arange(1000.0)}, {"step": 1})
    save_checkpoint(path, {"x": np.arange(1000.0) + 1}, {"step": 2})
    data = bytearray(path.read_bytes())
    if damage == "truncate":
        data = data[: len(data) // 2]
    else:
        data[len(data) // 3] ^= 0xFF
    path.write_bytes(bytes(data))
    with pytest.raises(CheckpointError) as info:
        load_checkpoint(path)
    assert str(path) in str(info.value) and info.value.previous == previous_path(path)
    assert "resume from it" in str(info.value)
    assert load_checkpoint(previous_path(path))[1]["step"] == 1


def test_missing_checkpoint(tmp_path):
    with pytest.raises(CheckpointError, match="does not exist"):
        load_checkpoint(tmp_path / "none.npz")


def test_failed_write_keeps_the_old_checkpoint(tmp_path, monkeypatch):
    path = tmp_path / "ck.npz"
    save_checkpoint(path, {"x": np.ones(3)}, {"step": 1})

    def broken(fh, **arrays):
        fh.write(b"PK\x03\x04 half a zip")
        raise OSError("disk full")

    monkeypatch.setattr(np, "savez", broken)
    with pytest.raises(OSError, match="disk full"):
        save_checkpoint(path, {"x": np.zeros(3)}, {"step": 2})
    assert load_checkpoint(path)[1]["step"] == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ck.npz"]  # the half-written file is gone


def test_a_directory_is_no_checkpoint_and_nothing_is_run_or_written(tmp_path):
    import equitissue as et

    folder = tmp_path / "runs"
    folder.mkdir()
    with pytest.raises(IsADirectoryError, match="is a directory; a checkpoint is a file"):
        save_checkpoint(folder, {"x": np.ones(3)}, {"step": 1})
    t = et.random_sheet(40, seed=0)
    with pytest.raises(IsADirectoryError, match="is a directory"):
        Plasticity().run(t, et.Loads(t), events=3, checkpoint=folder, out=tmp_path / "out")
    with pytest.raises(IsADirectoryError, match="save writes a file"):
        et.io.save(folder, t)
    with pytest.raises(et.EquitissueError, match="is a directory, not a saved tissue"):
        et.io.load(folder)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["runs"] and not any(folder.iterdir())


# -------------------------------------------------------------------- resume
def test_resume_in_process_is_bit_identical(tmp_path):
    full = worker.run(events=60)
    worker.run(checkpoint=tmp_path / "ck.npz", events=30)
    resumed = Plasticity.resume(tmp_path / "ck.npz", events=60)
    assert_same_run(full, resumed)


def test_sigkill_then_resume_is_bit_identical(tmp_path):
    ck, out = tmp_path / "ck.npz", tmp_path / "out"
    proc = subprocess.Popen([sys.executable, str(HERE / "plasticity_worker.py"), str(ck), str(out)],
                            env={**os.environ, "OPENBLAS_NUM_THREADS": "2"}, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 60
    while not ck.exists():
        assert proc.poll() is None, proc.stderr.read().decode()
        assert time.monotonic() < deadline, "no checkpoint within 60 s"
        time.sleep(0.005)
    alive = proc.poll() is None
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert alive and proc.returncode == -signal.SIGKILL
    assert not out.exists(), "the run finished before it was killed"
    steps = load_checkpoint(ck)[1]["n_steps"]
    assert 0 < steps < worker.EVENTS
    resumed = Plasticity.resume(ck)
    assert_same_run(worker.run(), resumed)
    assert (out / "samples.npz").exists()
    with np.load(out / "samples.npz") as saved:
        assert np.array_equal(saved["positions"], resumed.samples["positions"])


# ------------------------------------------------------------ format versions
def _as_format_2_parts(path: Path) -> tuple[dict, dict]:
    """A checkpoint's arrays and metadata without what format 3 added (event types, link rule, sizes)."""
    arrays, meta = load_checkpoint(path)
    arrays = {k: v for k, v in arrays.items() if k != "recorder_sizes"}
    meta = {k: v for k, v in meta.items() if k not in ("events", "link_rule")}
    meta["format"] = 2
    return arrays, meta


def test_format_2_checkpoint_still_resumes_bit_for_bit(tmp_path):
    ck = tmp_path / "ck.npz"
    worker.run(checkpoint=ck, events=30)
    save_checkpoint(ck, *_as_format_2_parts(ck))
    assert load_checkpoint(ck)[1]["format"] == 2
    assert_same_run(worker.run(events=60), Plasticity.resume(ck, events=60))
    assert load_checkpoint(ck)[1]["format"] == FORMAT  # the resumed run writes the current format


def _as_format_1(path: Path) -> None:
    """Rewrite a checkpoint in the layout of format 1 (tissue_<field>, loads_<field>,
    the tissue's normal_rule and link_defaults in the metadata)."""
    arrays, meta = _as_format_2_parts(path)
    old = {}
    for k, v in arrays.items():
        if k == "tissue/meta":
            meta.update(json.loads(str(v)))
        elif k.startswith(("tissue/", "loads/")):
            old[k.replace("/", "_", 1)] = v
        else:
            old[k] = v
    meta["format"] = 1
    save_checkpoint(path, old, meta)


def test_format_1_checkpoint_still_resumes_bit_for_bit(tmp_path):
    ck = tmp_path / "ck.npz"
    worker.run(checkpoint=ck, events=30)
    assert load_checkpoint(ck)[1]["format"] == FORMAT and "tissue/positions" in load_checkpoint(ck)[0]
    _as_format_1(ck)
    assert "tissue_positions" in load_checkpoint(ck)[0]
    assert_same_run(worker.run(events=60), Plasticity.resume(ck, events=60))
    assert load_checkpoint(ck)[1]["format"] == FORMAT  # the resumed run writes the current format


def test_unknown_checkpoint_format_names_the_version(tmp_path):
    ck = tmp_path / "ck.npz"
    worker.run(checkpoint=ck, events=2)
    arrays, meta = load_checkpoint(ck)
    save_checkpoint(ck, arrays, {**meta, "format": 7})
    with pytest.raises(ValueError,
                       match=r"checkpoint format 7 \(written by equitissue .*\); .* reads formats 1, 2 and 3"):
        Plasticity.resume(ck)
