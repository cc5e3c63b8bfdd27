"""How many BLAS/OpenMP threads pay, by problem size (the solvers' thread policy).

For each size and both unknown sets (planar 3N, full 6N) of scene (a)
(``random_sheet(n, k1 = k2 = 0.01)``, uniaxial F0, tol 1e-10), the same
Newton solve (fresh workspace) runs with every pool limited to 1 thread and
to 2 threads, alternately (1, 2, 1, 2, ...), ``--repeat`` times each, in one
process; then one CHOLMOD numeric refactorisation of the final matrix is
timed under each limit (best of 3, back to back). Prints min / median / max
of each, the ratio of the medians, Newton's cost in refactorisation
equivalents under each limit, and the machine's load average before and
after. ``threads="auto"`` in :func:`equitissue.equilibrate` uses one
thread below the size where two start to pay
(:data:`equitissue.solvers.threads.SINGLE_THREAD_BELOW`).

Run: ``.venv/bin/python studies/bench_threads.py [--sizes 1e3,3e3,1e4,3e4,1e5] [--repeat 3]``
Writes ``results/bench_threads/threads.csv``.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

import equitissue as et
from equitissue.io.arguments import positive_int
from equitissue.solvers import threads

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_newton import refactor_time  # noqa: E402


def _refactorisation(tissue, loads, planar: bool) -> float:
    """Best of 3 CHOLMOD numeric refactorisations of the matrix at ``tissue`` (s; ``bench_newton.refactor_time``)."""
    K, _ = et.stiffness_matrix(tissue, loads, planar=None if planar else False)
    return refactor_time(K, repeat=3)


def measure(n: int, planar: bool, repeat: int) -> dict:
    """Newton and refactorisation times with 1 and 2 threads for one size."""
    sheet = et.random_sheet(n, seed=0, k1=0.01, k2=0.01)
    loads = et.scenes.uniaxial(sheet, et.force_unit(sheet))
    runs = {1: [], 2: []}
    final = None
    for _ in range(repeat):
        for k in (1, 2):
            with threads.limited(k):
                t0 = time.perf_counter()
                r = et.equilibrate(sheet, loads, tol=1e-10, planar=None if planar else False, threads=None)
                runs[k].append(time.perf_counter() - t0)
            assert r.converged, r.message
            final = r.tissue
    row = {"n": n, "unknowns": "3N" if planar else "6N", "dofs": r.dofs}
    for k in (1, 2):
        with threads.limited(k):
            ref = _refactorisation(final, loads, planar)
        t = np.array(runs[k])
        row.update({f"newton_{k}t_min": t.min(), f"newton_{k}t_median": float(np.median(t)),
                    f"newton_{k}t_max": t.max(), f"refactor_{k}t": ref,
                    f"equivalents_{k}t": float(np.median(t)) / ref})
    row["ratio_2t_over_1t"] = row["newton_2t_median"] / row["newton_1t_median"]
    return row


def main(argv: list[str] | None = None) -> list[dict]:
    """Run the measurement and print the table (see the module docstring)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="1e3,3e3,1e4,3e4,1e5")
    ap.add_argument("--repeat", type=positive_int, default=3)
    ap.add_argument("--out", type=Path, default=Path("results/bench_threads"))
    args = ap.parse_args(argv)
    warm = et.random_sheet(200, seed=1)
    et.equilibrate(warm, et.scenes.uniaxial(warm, 1.0))
    load0 = os.getloadavg()
    rows = []
    for n in [int(float(s)) for s in args.sizes.split(",")]:
        for planar in (True, False):
            if n >= 100_000 and not planar:
                continue  # 6N at 1e5 takes ~30 s a solve; 3N shows the trend
            row = measure(n, planar, args.repeat)
            rows.append(row)
            print(f"N={n:>7} {row['unknowns']}  1 thread {row['newton_1t_min']:.3f}/{row['newton_1t_median']:.3f}/"
                  f"{row['newton_1t_max']:.3f} s ({row['equivalents_1t']:.1f} refact.)   2 threads "
                  f"{row['newton_2t_min']:.3f}/{row['newton_2t_median']:.3f}/{row['newton_2t_max']:.3f} s "
                  f"({row['equivalents_2t']:.1f} refact.)   2t/1t {row['ratio_2t_over_1t']:.2f}", flush=True)
    load1 = os.getloadavg()
    print(f"load average (1, 5, 15 min) before {load0}, after {load1}")
    et.sweep.to_csv(rows, args.out / "threads.csv")
    return rows


if __name__ == "__main__":
    main()
