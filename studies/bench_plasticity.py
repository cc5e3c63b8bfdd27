"""Speed of the plasticity layer (issue 5, "Speed").

For a stretched, clamped sheet (the Fig. 5 scene at ``F = 3.2 F0`` per side,
scaled with the width for larger sheets) it runs Gillespie plasticity and
reports events per second and the cost of one event's re-equilibration
(Newton, warm started, kept sparsity pattern) in CHOLMOD
refactorisation-equivalents: the wall time of the step's ``equilibrate``
calls divided by one numeric refactorisation (``Factor.cholesky_inplace``)
of the same matrix, the planar Hessian on the run's pattern (links plus
Delaunay pairs closer than ``d_max (1 + margin)``, the extra pairs entered as
zero-stiffness links), timed in the same process after every chunk of 250
events (the run is checkpointed and resumed between chunks, which leaves its
trajectory unchanged bit for bit) with the same single BLAS thread: on a
shared machine the refactorisation time itself drifts, so each event is
compared with one measured close to it.

    .venv/bin/python studies/bench_plasticity.py            # N = 1100 and 1e4
    .venv/bin/python studies/bench_plasticity.py --quick    # N = 1100, 300 events
    .venv/bin/python studies/bench_plasticity.py --threads  # BLAS threads vs bit-reproducibility

Writes results/bench_plasticity.csv and .json (``--threads``: prints, for a
40-event run on a 3000-particle sheet started in fresh processes with
``OPENBLAS_NUM_THREADS`` = 1 and 2, a hash of the trajectory, unpinned and
pinned to 1 thread).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import scipy.sparse as sp
from sksparse import cholmod

import equitissue as et
from equitissue.build import delaunay_links
from equitissue.plasticity import Plasticity, PlasticityParams, pinned_blas_threads
from equitissue.plasticity.observers import Observers

RESULTS = Path(__file__).resolve().parent.parent / "results"


def scene(n: int, seed: int = 0) -> tuple[et.Tissue, et.Loads]:
    """Stretched (``F = 3.2 F0`` per 33 length units of width) and clamped (eq ``fix1``)."""
    sheet = et.random_sheet(n, seed=seed)
    force = 3.2 * et.force_unit(sheet) * np.sqrt(n / 1100.0)
    stretched = et.equilibrate(sheet, et.scenes.uniaxial(sheet, force=force), raise_on_failure=True).tissue
    return stretched, et.scenes.clamp(stretched)


def refactor_seconds(tissue: et.Tissue, loads: et.Loads, params: PlasticityParams, repeats: int = 15) -> float:
    """Median time of one CHOLMOD numeric refactorisation of the planar Hessian on the run's pattern."""
    near = delaunay_links(tissue.positions, params.d_max * (1 + params.pattern_margin), dims=2)
    own = {tuple(x) for x in np.sort(tissue.links, axis=1).tolist()}
    extra = np.array([x for x in near.tolist() if tuple(x) not in own], dtype=np.int64).reshape(-1, 2)
    padded = tissue.copy()
    if len(extra):
        padded.add_links(extra, k1=0.0, k2=0.0, k3=0.0, f_star=1.0)
    K, _ = et.stiffness_matrix(padded, loads)
    K = sp.tril(K).tocsc()
    factor = cholmod.analyze(K, mode="supernodal")
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        factor.cholesky_inplace(K)
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def bench(n: int, events: int, tol: float, seed: int = 1, chunk: int = 250) -> dict:
    """Run ``events`` events in chunks of ``chunk`` (checkpoint, resume: the same trajectory bit for
    bit) and time one refactorisation of the current matrix after each chunk, so every event's cost
    is divided by a refactorisation measured minutes, not a whole run, away from it."""
    t0 = time.perf_counter()
    with pinned_blas_threads(1):
        tissue, loads = scene(n)
    setup = time.perf_counter() - t0
    params = PlasticityParams(tol=tol)
    spans = []  # (first step, end step, refactorisation seconds)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "ckpt.npz"
        run = Plasticity(params).run(tissue, loads, events=min(chunk, events), seed=seed, checkpoint=path,
                                     checkpoint_every=10**9, observe=Observers(interval=1.0, positions=False))
        while True:
            with pinned_blas_threads(1):
                ref = refactor_seconds(run.tissue, loads, params)
            spans.append((spans[-1][1] if spans else 0, len(run.events["wall"]), ref))
            if run.n_events >= events:
                break
            run = Plasticity.resume(path, events=min(events, run.n_events + chunk))
    ev = run.events
    per_step = np.concatenate([np.full(end - start, ref) for start, end, ref in spans])
    cost = ev["wall"] / per_step
    refs = np.array([ref for *_, ref in spans])
    kinds = {0: "removal", 1: "insertion"}
    row = dict(n=n, events=run.n_events, steps=run.n_steps, tol=tol, setup_s=setup,
               wall_s=run.stats["wall_time"], events_per_s=run.stats["events_per_second"],
               simulated_s=run.time, refactor_ms=1e3 * float(refs.mean()), refactor_min_ms=1e3 * float(refs.min()),
               refactor_max_ms=1e3 * float(refs.max()), equilibrate_ms=1e3 * float(ev["wall"].mean()),
               cost_refactor_equiv=float(cost.mean()), cost_median=float(np.median(cost)),
               cost_worst_chunk=float(max(cost[a:b].mean() for a, b, _ in spans)),
               newton_iterations=float(ev["iterations"].mean()), factorizations=float(ev["factorizations"].mean()),
               rates_ms=1e3 * run.stats["rates_wall_per_step"], pattern_rebuilds=run.stats["pattern_rebuilds"],
               fallbacks=int((ev["substeps"] > 0).sum()))
    for code, name in kinds.items():
        sel = ev["kind"] == code
        row[f"cost_{name}"] = float(cost[sel].mean()) if sel.any() else float("nan")
        row[f"iterations_{name}"] = float(ev["iterations"][sel].mean()) if sel.any() else float("nan")
    return row


def trajectory_hash(pinned: bool) -> str:
    """Hash of a short run's trajectory (40 events, N = 3000), BLAS threads pinned to 1 or not."""
    with pinned_blas_threads(1):
        tissue, loads = scene(3000)
    run = Plasticity().run(tissue, loads, events=40, seed=1, observe=Observers(interval=0.5),
                           blas_threads=1 if pinned else None)
    return hashlib.sha256(run.samples["positions"].tobytes() + run.tissue.positions.tobytes()).hexdigest()[:16]


def threads_check() -> None:
    for pinned in (False, True):
        for threads in ("1", "2"):
            env = {**os.environ, "OPENBLAS_NUM_THREADS": threads}
            code = f"import bench_plasticity as b; print(b.trajectory_hash({pinned}))"
            out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True,
                                 cwd=Path(__file__).resolve().parent)
            print(f"OPENBLAS_NUM_THREADS={threads} pinned={pinned}: {out.stdout.strip()}", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--threads", action="store_true")
    args = ap.parse_args()
    if args.threads:
        threads_check()
        return
    cases = [(1100, 300, 1e-9)] if args.quick else [(1100, 2000, 1e-9), (1100, 2000, 1e-6), (10000, 300, 1e-9)]
    rows = []
    for n, events, tol in cases:
        row = bench(n, events, tol, chunk=250 if n < 5000 else 100)
        rows.append(row)
        print(json.dumps({k: (float(f"{v:.4g}") if isinstance(v, float) else v) for k, v in row.items()}), flush=True)
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "bench_plasticity.json").write_text(json.dumps(rows, indent=1))
    keys = list(rows[0])
    with open(RESULTS / "bench_plasticity.csv", "w") as fh:
        fh.write(",".join(keys) + "\n")
        for r in rows:
            fh.write(",".join(str(r[k]) for k in keys) + "\n")


if __name__ == "__main__":
    main()
