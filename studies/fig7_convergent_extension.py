"""Fig. 7: convergent extension driven by active intercalation.

Scene (paper, "Active intercalation"): a stress-free random sheet, no
loads, orientation-dependent rates with ``alpha = 1`` (eqs ``link_insert2``,
``link_removal2``): links along ``p`` form (``(u.p)^2``), links across ``p``
break (``1 - (u.p)^2``); the removals are the random detachments that drive
the movement. ``p = e_x``. Runs of 300 events (as in the paper) and a longer
run, several seeds.

Deformation: the displacement field is fitted by an affine map
``u = (F - I) r + c`` (least squares over all particles); ``F_pp - 1`` is the
strain along ``p``, ``F_qq - 1`` across it. Also the change of the standard
deviation of the positions along and across ``p``.

Run: ``python studies/fig7_convergent_extension.py [--quick] [--workers N] [--scheduler ADDR] [--out DIR]
[--n N] [--seeds S] [--long EVENTS]``
Writes ``results/fig7_convergent_extension/`` (``--quick``:
``results/quick/fig7_convergent_extension/``): ``runs.jsonl`` (sweep records,
resumable), ``runs.csv``, ``summary.csv`` (deformation per run length) and
``fig7_convergent_extension.png`` (:mod:`common`). Quick: N = 80, 2 seeds,
150 and 300 events (seconds).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

import equitissue as et
from equitissue.io.arguments import positive_int
from equitissue.plasticity import Plasticity, PlasticityParams
from equitissue.plasticity.observers import Observers

sys.path.insert(0, str(Path(__file__).resolve().parent))
import common  # noqa: E402

NAME = "fig7_convergent_extension"
#: Result keys summarised per run length (mean and std over seeds).
KEYS = ("strain_along_p", "strain_across_p", "shear", "spread_along_p", "spread_across_p", "time",
        "links_along_fraction_start", "links_along_fraction_end", "wall")


def affine(r0: np.ndarray, r1: np.ndarray) -> np.ndarray:
    """Deformation gradient F (2 x 2) of the least-squares affine map r0 -> r1 (in-plane)."""
    X = np.column_stack([r0[:, :2], np.ones(len(r0))])
    coef, *_ = np.linalg.lstsq(X, r1[:, :2], rcond=None)
    return coef[:2].T


def task(n: int, seed: int, events: int) -> dict:
    """One active-intercalation run (sweep task); p = e_x."""
    sheet = et.random_sheet(n, seed=seed)
    t0 = time.perf_counter()
    run = Plasticity(PlasticityParams(alpha=1.0, polarity=(1.0, 0.0, 0.0))).run(
        sheet, events=events, seed=seed, observe=Observers(interval=5.0, positions=False))
    r0, r1 = sheet.positions, run.tissue.positions
    F = affine(r0, r1)
    spread = r1[:, :2].std(0) / r0[:, :2].std(0)
    s = run.samples
    return dict(strain_along_p=F[0, 0] - 1, strain_across_p=F[1, 1] - 1, shear=0.5 * (F[0, 1] + F[1, 0]),
                spread_along_p=spread[0] - 1, spread_across_p=spread[1] - 1, time=run.time,
                links_start=sheet.n_links, links_end=run.tissue.n_links,
                links_along_fraction_end=float(s["n_links_par"][-1] / s["n_links"][-1]),
                links_along_fraction_start=float(s["n_links_par"][0] / s["n_links"][0]),
                r0=r0[:, :2], r1=r1[:, :2], links=run.tissue.links, wall=time.perf_counter() - t0)


def analyse(records: list[dict]) -> list[dict]:
    """Mean and std over seeds of :data:`KEYS` per run length (``summary.csv``).

    Parameters
    ----------
    records : list of dict
        Sweep records of :func:`task`.

    Returns
    -------
    list of dict
        One row per number of events: ``events``, ``runs``, ``n``, ``<key>_mean``, ``<key>_std``.
    """
    rows = []
    for events in sorted({r["params"]["events"] for r in records}):
        runs = [r["result"] for r in records if r["params"]["events"] == events]
        row = dict(events=events, runs=len(runs), n=records[0]["params"]["n"])
        for k in KEYS:
            x = np.array([r[k] for r in runs], float)
            row[f"{k}_mean"], row[f"{k}_std"] = float(x.mean()), float(x.std(ddof=1)) if len(x) > 1 else 0.0
        rows.append(row)
    return rows


def figure(records: list[dict]):
    """Initial sheet, then per run length the final sheet and the displacements (seed 1; returned)."""
    from matplotlib.collections import LineCollection

    plt = common.pyplot()
    groups = sorted({r["params"]["events"] for r in records})
    first = {g: next(r["result"] for r in records if r["params"]["events"] == g and r["params"]["seed"] == 1)
             for g in groups}
    fig, axes = plt.subplots(1, 1 + 2 * len(groups), figsize=(5 * (1 + 2 * len(groups)), 4.8))
    r0 = np.asarray(first[groups[0]]["r0"])
    axes[0].plot(r0[:, 0], r0[:, 1], ".", ms=3)
    axes[0].set_title("a: initial configuration")
    for j, g in enumerate(groups):
        res = first[g]
        r1, links = np.asarray(res["r1"]), np.asarray(res["links"], int)
        ax = axes[1 + 2 * j]
        ax.add_collection(LineCollection(r1[links], lw=0.5, color="k"))
        ax.plot(r1[:, 0], r1[:, 1], ".", ms=2)
        ax.set_title(f"b: after {g} events (t = {res['time']:.0f} s)")
        ax = axes[2 + 2 * j]
        d = r1 - r0
        ax.quiver(r0[:, 0], r0[:, 1], d[:, 0], d[:, 1], angles="xy", scale_units="xy", scale=1, width=0.003)
        ax.set_title(f"c: displacements, {g} events (p = x)")
    for ax in axes:
        ax.set_aspect("equal")
        ax.autoscale()
    fig.tight_layout()
    return fig


def grid(quick: bool, n: int | None = None, seeds: int | None = None, long: int | None = None) -> list[dict]:
    """Sweep points: the paper's 300 events and a longer run, per seed (quick: N = 80, 150 and 300 events)."""
    n = n or (80 if quick else 400)
    seeds = seeds or (2 if quick else 3)
    short, long = (150, long or 300) if quick else (300, long or 6000)
    return [dict(n=n, seed=s, events=e) for e in (short, long) for s in range(1, seeds + 1)]


def run(quick: bool = False, out: Path | None = None, *, scheduler=None, workers: int | None = None,
        quiet: bool = False, n: int | None = None, seeds: int | None = None, long: int | None = None) -> dict:
    """Run the study (:mod:`common` outputs).

    Parameters
    ----------
    quick : bool
        N = 80, 2 seeds, 150 and 300 events (seconds).
    out : Path, optional
        Output folder (default ``results/fig7_convergent_extension/``, quick
        ``results/quick/fig7_convergent_extension/``).
    scheduler, workers, quiet
        Sweep options (:func:`equitissue.sweep.run_sweep`).
    n, seeds : int, optional
        Sheet size and seeds (default 400 and 3; quick 80 and 2).
    long : int, optional
        Events of the longer run (default 6000; quick 300).

    Returns
    -------
    dict
        ``records``, ``rows`` (deformation per run length), and ``out``, ``png``, ``files``,
        ``wall_time``.
    """
    study = common.Study(NAME, quick, out)
    records = study.sweep(task, grid(quick, n, seeds, long), scheduler=scheduler, workers=workers, quiet=quiet)
    rows = analyse(records)
    study.table(rows, "summary")
    study.figure(figure(records), dpi=120)
    return study.result(records=records, rows=rows)


def main(argv: list[str] | None = None) -> dict:
    """Command line: the common options and ``--n``, ``--seeds``, ``--long``; prints the summary."""
    parser = common.parser(__doc__)
    parser.add_argument("--n", type=positive_int, default=None, help="particles (default 400, quick 80)")
    parser.add_argument("--seeds", type=positive_int, default=None, help="seeds (default 3, quick 2)")
    parser.add_argument("--long", type=positive_int, default=None,
                        help="events of the longer run (default 6000, quick 300)")
    args = parser.parse_args(argv)
    res = run(**common.sweep_options(args), n=args.n, seeds=args.seeds, long=args.long)
    common.print_rows(res["rows"], 4)
    common.print_done(res)
    return res


if __name__ == "__main__":
    main()
