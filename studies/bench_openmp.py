"""CHOLMOD's OpenMP teams: refactorisation time with one-thread teams and without.

Debian's CHOLMOD opens OpenMP regions of a fixed team size around small loops
of its supernodal factorisation (``equitissue/_openmp.py``); equitissue loads
it with ``OMP_THREAD_LIMIT=1``. This study measures what that limit saves.
For each case (``random_sheet(n, seed=0, k1 = k2 = 0.01)`` under uniaxial F0,
its stiffness matrix at the start, planar 3N or full 6N), fresh processes
alternate between the two settings (limited, unlimited, limited, ...;
unlimited = ``OMP_THREAD_LIMIT=64``, which equitissue respects), ``--repeat``
processes each. Each process times 7 numeric refactorisations of one analysed
matrix (BLAS pools limited to one thread, as plastic runs and solves below
5e4 unknowns have them) and reports their median, its voluntary context
switches per refactorisation and a checksum of one solve (the two settings
must give the same bits). All of that twice: with the second core idle, and
with a busy loop on it (``--no-busy`` skips that half). Prints min / median /
max over the processes and the ratio of the medians.

Run: ``.venv/bin/python studies/bench_openmp.py [--repeat 3] [--cases 1100:3N,10000:3N,10000:6N]``
(``--quick``: one 300-cell case, 2 processes each, no busy half). Writes
``openmp.csv`` to ``results/bench_openmp/`` (``results/quick/bench_openmp/``).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import output_dir  # noqa: E402

NAME = "bench_openmp"
SETTINGS = {"limited": "1", "unlimited": "64"}

_CHILD = r"""
import json, resource, sys, time
import numpy as np
import scipy.sparse as sp
import equitissue as et
from equitissue.solvers.threads import openmp_thread_limit
from sksparse.cholmod import analyze
n, planar = int(sys.argv[1]), sys.argv[2] == "3N"
sheet = et.random_sheet(n, seed=0, k1=0.01, k2=0.01)
K, _ = et.stiffness_matrix(sheet, et.scenes.uniaxial(sheet, et.force_unit(sheet)), planar=None if planar else False)
lower = sp.tril(K, format="csc")
beta = 1e-8 * float(np.abs(K.diagonal()).mean())
with et.solvers.threads.limited(1):
    factor = analyze(lower, mode="supernodal")
    factor.cholesky_inplace(lower, beta=beta)
    times = []
    before = resource.getrusage(resource.RUSAGE_SELF).ru_nvcsw
    for _ in range(7):
        t0 = time.perf_counter()
        factor.cholesky_inplace(lower, beta=beta)
        times.append(time.perf_counter() - t0)
    switches = (resource.getrusage(resource.RUSAGE_SELF).ru_nvcsw - before) / 7
    checksum = float(factor(np.ones(K.shape[0])).sum())
print(json.dumps({"ms": 1e3 * float(np.median(times)), "switches": switches,
                  "checksum": checksum.hex(), "thread_limit": openmp_thread_limit(),
                  "unknowns": K.shape[0]}))
"""


def _one(n: int, unknowns: str, setting: str) -> dict:
    """One fresh process's refactorisation median under ``setting``."""
    env = {**os.environ, "OMP_THREAD_LIMIT": SETTINGS[setting]}
    out = subprocess.run([sys.executable, "-c", _CHILD, str(n), unknowns], env=env,
                         capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def _busy_loop() -> subprocess.Popen:
    """A process that keeps the second core busy (a pure-Python loop)."""
    return subprocess.Popen([sys.executable, "-c", "while True: pass"])


def measure(n: int, unknowns: str, repeat: int, busy: bool) -> dict:
    """Alternating processes of both settings for one case."""
    spinner = _busy_loop() if busy else None
    try:
        time.sleep(0.5 if busy else 0.0)
        runs = {s: [] for s in SETTINGS}
        for _ in range(repeat):
            for s in SETTINGS:
                runs[s].append(_one(n, unknowns, s))
    finally:
        if spinner is not None:
            spinner.kill()
            spinner.wait()
    row = {"n": n, "unknowns_kind": unknowns, "other_core": "busy" if busy else "idle",
           "unknowns": runs["limited"][0]["unknowns"]}
    for s, rs in runs.items():
        ms = np.array([r["ms"] for r in rs])
        row |= {f"{s}_min_ms": ms.min(), f"{s}_median_ms": float(np.median(ms)), f"{s}_max_ms": ms.max(),
                f"{s}_switches": float(np.median([r["switches"] for r in rs])),
                f"{s}_thread_limit": rs[0]["thread_limit"]}
    row["ratio"] = row["unlimited_median_ms"] / row["limited_median_ms"]
    row["same_bits"] = len({r["checksum"] for rs in runs.values() for r in rs}) == 1
    return row


def run(cases: list[tuple[int, str]], repeat: int, busy: bool, out: Path, quiet: bool = False) -> list[dict]:
    """Measure every case (idle, then busy) and write ``openmp.csv``."""
    rows = []
    for other in ([False, True] if busy else [False]):
        for n, unknowns in cases:
            row = measure(n, unknowns, repeat, other)
            rows.append(row)
            if not quiet:
                print(f"{n:>6} cells {unknowns} ({row['unknowns']} unknowns), other core {row['other_core']}: "
                      f"limited {row['limited_min_ms']:.1f} / {row['limited_median_ms']:.1f} / "
                      f"{row['limited_max_ms']:.1f} ms ({row['limited_switches']:.0f} switches), "
                      f"unlimited {row['unlimited_min_ms']:.1f} / {row['unlimited_median_ms']:.1f} / "
                      f"{row['unlimited_max_ms']:.1f} ms ({row['unlimited_switches']:.0f} switches), "
                      f"ratio {row['ratio']:.2f}, same bits {row['same_bits']}", flush=True)
    from equitissue.sweep import to_csv  # the parent imports the library only here: children are measured

    to_csv(rows, out / "openmp.csv")
    return rows


def main(argv: list[str] | None = None) -> list[dict]:
    """Command line (module docstring)."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--out", type=Path, default=None)
    parser.add_argument("--repeat", type=int, default=3, help="rounds, >= 1 (default 3)")
    parser.add_argument("--cases", default="1100:3N,10000:3N,10000:6N")
    parser.add_argument("--no-busy", action="store_true")
    args = parser.parse_args(argv)
    if args.repeat < 1:  # checked here: this parent process does not import equitissue
        parser.error(f"argument --repeat: must be a positive integer, got {args.repeat}")
    cases = [(int(float(c.split(":")[0])), c.split(":")[1]) for c in args.cases.split(",")]
    if args.quick:
        cases, args.repeat, args.no_busy = [(300, "3N")], 2, True
    load = os.getloadavg()[0]
    rows = run(cases, args.repeat, not args.no_busy, output_dir(NAME, args.quick, args.out))
    print(f"load average {load:.2f} before, {os.getloadavg()[0]:.2f} after")
    return rows


if __name__ == "__main__":
    main()
