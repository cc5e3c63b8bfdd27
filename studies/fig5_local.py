"""Fig. 5 with local relaxation: does tau approach the paper's 30 / 50 / 70 s? (issue 13)

The authors' code relaxes only the particles within a few link hops of each event, so distant
particles and the clamps feel an event late. ``PlasticityParams(local_hops=k)`` does the same
(the others held in place during the event's solve; waits without an event still relax
everything). This study runs the Fig. 5 scene of :mod:`fig5_relaxation` (N = 400, the ``fig2``
load, 3.2 F0 per side, clamped by eq ``fix1``) with global relaxation and with k = 3 and 1 hops,
fits ``f(t) = p + (1 - p) exp(-t / tau)`` to the held force of each run
(:func:`fig5_relaxation.fit`) and reports tau and the plateau per setting (mean +- std over
seeds).

    .venv/bin/python studies/fig5_local.py            # N = 400, F* = F0/3, 60 s, 3 seeds, k = global, 3, 1
    .venv/bin/python studies/fig5_local.py --quick    # N = 100, 2 seeds, 5 s

Writes ``runs.csv`` and ``summary.csv`` into ``results/fig5_local/`` (``results/quick/...``).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

import equitissue as et
from equitissue.io.arguments import positive_finite, positive_int
from equitissue.plasticity import Observers, Plasticity, PlasticityParams

sys.path.insert(0, str(Path(__file__).resolve().parent))
import common  # noqa: E402
import fig5_relaxation as f5  # noqa: E402

NAME = "fig5_local"
HOPS = (None, 3, 1)


def one(n: int, seed: int, hops: int | None, until: float, f_star: float, tol: float = 1e-9) -> dict:
    """One relaxation run; tau and plateau of its held force.

    Parameters
    ----------
    n, seed : int
        Sheet size and seed (scene and plasticity).
    hops : int or None
        ``PlasticityParams.local_hops`` (None: global relaxation).
    until : float
        Simulated time, s.
    f_star : float
        ``F*`` in ``F0``.
    tol : float
        Newton tolerance of every re-equilibration (``PlasticityParams.tol``, ``F0``).

    Returns
    -------
    dict
        ``hops``, ``tol``, ``seed``, ``tau``, ``plateau``, ``events``, ``wall``.
    """
    tissue, loads, _ = f5.scene(n, seed, "fig2")
    params = PlasticityParams(f_star=f_star * et.force_unit(tissue), local_hops=hops, tol=tol)
    t0 = time.perf_counter()
    run = Plasticity(params).run(tissue, loads, until=until, seed=seed, progress=False,
                                 observe=Observers(interval=1.0, positions=False))
    held = run.samples["group_force"][:, 1, 0]
    plateau, tau, _, _ = f5.fit(run.samples["time"], held / held[0])
    return dict(hops="global" if hops is None else hops, tol=tol, seed=seed, tau=tau, plateau=plateau,
                events=run.n_events, wall=time.perf_counter() - t0)


def run(quick: bool = False, out: Path | None = None, *, seeds: int = 3, until: float = 60.0,
        f_star: float = 1.0 / 3.0, hops: tuple = HOPS, tol: float = 1e-9) -> dict:
    """All settings of :data:`HOPS` over ``seeds`` seeds; writes ``runs.csv`` and ``summary.csv``.

    Parameters
    ----------
    quick : bool
        N = 100, 2 seeds, 5 s (into ``results/quick/fig5_local``).
    out : Path, optional
        Output folder.
    seeds : int
        Seeds 1..seeds.
    until : float
        Simulated time per run, s.
    f_star : float
        ``F*`` in ``F0``.
    hops : tuple
        Settings of ``local_hops`` (None: global).
    tol : float
        Newton tolerance (``F0``); the authors' code relaxes to about 3e-2 per particle.

    Returns
    -------
    dict
        ``runs``, ``rows`` (summary), ``out``, ``files``.
    """
    n = 100 if quick else 400
    seeds, until = (2, 5.0) if quick else (seeds, until)
    out = common.output_dir(NAME, quick, out)
    runs = [one(n, s, h, until, f_star, tol) for h in hops for s in range(1, seeds + 1)]
    rows = []
    for h in hops:
        label = "global" if h is None else h
        group = [r for r in runs if r["hops"] == label]
        tau = np.array([r["tau"] for r in group])
        plateau = np.array([r["plateau"] for r in group])
        rows.append(dict(hops=label, tol=tol, n=n, f_star=f_star, until=until, runs=len(group),
                         tau_mean=float(np.nanmean(tau)), tau_std=float(np.nanstd(tau, ddof=1)),
                         plateau_mean=float(np.nanmean(plateau)), plateau_std=float(np.nanstd(plateau, ddof=1)),
                         events_mean=float(np.mean([r["events"] for r in group]))))
    files = [out / "runs.csv", out / "summary.csv"]
    for path, table in zip(files, (runs, rows), strict=True):
        keys = list(table[0])
        path.write_text(",".join(keys) + "\n" + "".join(",".join(str(r[k]) for k in keys) + "\n" for r in table))
    return dict(runs=runs, rows=rows, out=out, files=files)


def main(argv: list[str] | None = None) -> dict:
    """Command line (module docstring)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--seeds", type=positive_int, default=3)
    ap.add_argument("--until", type=positive_finite, default=60.0)
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--hops", default="global,3,1", help="comma-separated local_hops settings (global: None)")
    ap.add_argument("--tol", type=positive_finite, default=1e-9, help="Newton tolerance of every re-equilibration (F0)")
    args = ap.parse_args(argv)
    hops = tuple(None if h == "global" else int(h) for h in args.hops.split(","))
    res = run(args.quick, args.out, seeds=args.seeds, until=args.until, hops=hops, tol=args.tol)
    for r in res["rows"]:
        print(r, flush=True)
    return res


if __name__ == "__main__":
    main()
