"""The sweep runner: local pool and Dask give the same records, resume, kill."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from equitissue.sweep import SweepError, canonical, load_records, run_sweep, to_csv


def counted(x: float, seed: int, log: str) -> dict:
    """A deterministic task that records each call as a file in ``log``."""
    import numpy as np

    Path(log, f"{x}-{seed}-{time.monotonic_ns()}-{os.getpid()}").touch()
    rng = np.random.default_rng(seed)
    return {"y": float(x**2 + rng.normal()), "v": np.arange(3) * x, "nested": {"n": np.int64(seed)}}


def flaky(x: float, log: str, fail: str) -> dict:
    """Raises for x in the file ``fail`` (if it exists)."""
    if Path(fail).exists() and x in json.loads(Path(fail).read_text()):
        raise ValueError(f"planned failure at x={x}")
    return counted(x, 0, log)


def slow(x: float, log: str) -> dict:
    time.sleep(0.15)
    return counted(x, 1, log)


def calls(log: Path) -> int:
    return len(list(log.iterdir()))


@pytest.fixture
def log(tmp_path: Path) -> Path:
    d = tmp_path / "calls"
    d.mkdir()
    return d


def points(log: Path, n: int = 6) -> list[dict]:
    return [{"x": 0.5 * i, "seed": i % 2, "log": str(log)} for i in range(n)]


def test_local_records_order_and_resume(tmp_path, log):
    out = tmp_path / "s.jsonl"
    params = points(log)
    first = run_sweep(counted, params, out, workers=2, quiet=True)
    assert [r["params"] for r in first] == params
    assert calls(log) == len(params)
    assert len(out.read_text().splitlines()) == len(params)
    again = run_sweep(counted, params + params[:2], out, workers=2, quiet=True)  # duplicates too
    assert calls(log) == len(params)  # nothing recomputed
    assert again[: len(params)] == first and again[len(params):] == first[:2]
    assert first[1]["result"]["v"] == [0.0, 0.5, 1.0] and first[1]["result"]["nested"] == {"n": 1}


def test_dask_equals_local(tmp_path, log):
    distributed = pytest.importorskip("dask.distributed")
    params = points(log, 5)
    local = run_sweep(counted, params, tmp_path / "local.jsonl", workers=2, quiet=True)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None) as cluster:
        remote = run_sweep(counted, params, tmp_path / "dask.jsonl", scheduler=cluster.scheduler_address,
                           quiet=True)
        with distributed.Client(cluster) as client:  # a client works too, and resumes
            again = run_sweep(counted, params, tmp_path / "dask.jsonl", scheduler=client, quiet=True)
    assert remote == local == again
    assert calls(log) == 2 * len(params)


def test_failures_keep_finished_points_and_rerun_completes(tmp_path, log):
    out, fail = tmp_path / "f.jsonl", tmp_path / "fail.json"
    fail.write_text(json.dumps([1.0, 2.0]))
    params = [{"x": float(x), "log": str(log), "fail": str(fail)} for x in range(5)]
    with pytest.raises(SweepError, match="2 task") as err:
        run_sweep(flaky, params, out, workers=1, quiet=True)
    assert sorted(p["x"] for p, _ in err.value.failures) == [1.0, 2.0]
    assert "planned failure" in err.value.failures[0][1]
    assert len(load_records(out)) == 3 and calls(log) == 3
    fail.unlink()
    records = run_sweep(flaky, params, out, workers=1, quiet=True)
    assert calls(log) == 5 and [r["params"]["x"] for r in records] == [0.0, 1.0, 2.0, 3.0, 4.0]


def test_killed_sweep_resumes(tmp_path, log):
    """SIGKILL a sweep half-way (also leaving a partial line): rerun completes, no recomputation."""
    out = tmp_path / "k.jsonl"
    params = [{"x": float(x), "log": str(log)} for x in range(8)]
    here = str(Path(__file__).parent)
    code = (f"import json, sys; sys.path.insert(0, {here!r}); from test_sweep import slow; "
            "from equitissue.sweep import run_sweep; "
            "run_sweep(slow, json.loads(sys.argv[1]), sys.argv[2], workers=1, quiet=True)")
    proc = subprocess.Popen([sys.executable, "-c", code, json.dumps(params), str(out)], start_new_session=True)
    try:
        deadline = time.monotonic() + 60
        while (not out.exists() or len(out.read_text().splitlines()) < 2) and time.monotonic() < deadline:
            time.sleep(0.02)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    kept = load_records(out)
    assert 2 <= len(kept) < len(params)
    with open(out, "a") as fh:
        fh.write('{"params": {"x": 99')  # a line cut short by the kill
    before = calls(log)
    records = run_sweep(slow, params, out, workers=1, quiet=True)
    assert calls(log) - before == len(params) - len(kept)
    assert [r["params"] for r in records] == params
    assert len(out.read_text().splitlines()) == len(params)


def test_to_csv(tmp_path, log):
    records = run_sweep(counted, points(log, 3), tmp_path / "c.jsonl", workers=1, quiet=True)
    path = to_csv(records, tmp_path / "c.csv")
    rows = list(csv.DictReader(open(path)))
    assert list(rows[0]) == ["x", "seed", "log", "y", "v", "nested.n"]
    assert float(rows[2]["x"]) == 1.0 and json.loads(rows[2]["v"]) == [0.0, 1.0, 2.0]
    assert canonical({"b": 1, "a": [1, 2]}) == '{"a":[1,2],"b":1}'


def _children(pid: int) -> list[int]:
    """Pids of the live processes whose parent is ``pid`` (Linux /proc)."""
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid and fields[0] != "Z":
                found.append(int(entry.name))
    return found


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs Linux /proc")
def test_sigkilled_sweep_leaves_no_workers(tmp_path, log):
    """kill -9 of the sweep process: its pool workers and the resource tracker end within seconds."""
    out = tmp_path / "w.jsonl"
    params = [{"x": float(x), "log": str(log)} for x in range(40)]
    here = str(Path(__file__).parent)
    code = (f"import json, sys; sys.path.insert(0, {here!r}); from test_sweep import slow; "
            "from equitissue.sweep import run_sweep; "
            "run_sweep(slow, json.loads(sys.argv[1]), sys.argv[2], workers=2, quiet=True)")
    proc = subprocess.Popen([sys.executable, "-c", code, json.dumps(params), str(out)])
    deadline = time.monotonic() + 60
    while calls(log) < 2 and time.monotonic() < deadline:
        time.sleep(0.02)
    children = _children(proc.pid)
    assert len(children) >= 2  # the workers (and the resource tracker)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    deadline = time.monotonic() + 10
    while any(_alive(c) for c in children) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not any(_alive(c) for c in children)


def test_points_of_another_version_are_recomputed(tmp_path, log):
    out = tmp_path / "v.jsonl"
    params = points(log, 3)
    run_sweep(counted, params, out, workers=1, quiet=True)
    lines = [json.loads(line) for line in out.read_text().splitlines()]
    assert {rec["equitissue"] for rec in lines} == {__import__("equitissue").__version__}
    lines[0]["equitissue"] = "0.0.1"
    out.write_text("".join(json.dumps(rec) + "\n" for rec in lines))
    before = calls(log)
    with pytest.warns(UserWarning, match=r"1 finished point\(s\) were computed by equitissue 0.0.1"):
        records = run_sweep(counted, params, out, workers=1, quiet=True)
    assert calls(log) - before == 1 and [r["params"] for r in records] == params
