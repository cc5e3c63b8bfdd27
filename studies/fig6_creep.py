"""Fig. 6: creep under a constant uniaxial load, hardened edges.

Scene (paper, "Creep under constant tension"): the uniaxial load of eq
``uniax`` is held constant; the loaded particles (the two 10% stripes) are
hardened: their rotations are locked (``Q_i = 0`` of eq ``relaxM``,
:meth:`Loads.lock_rotation`) and every link touching them, also links
inserted later, has ``F*`` multiplied by ``PlasticityParams.hardening`` (10).
Plasticity starts from the elastic equilibrium under the load. The strain
is the change of the distance between the mean x of the two stripes,
relative to the unloaded sheet. A run ends at ``until`` or when the sample
ruptures (a loaded fragment detaches: no equilibrium).

Necking: (1) the strain rate increases: ratio of the slope of a linear fit
over the last third of the run to that over the first third; (2) the width
profile (transverse extent in 10 bins along x) narrows in the middle:
neck index = mean width of bins 4-5 over that of bins 1 and 8, at the end
relative to the start.

Loads as in ``fig5_relaxation``: ``fig2`` (3.2 F0 per side) and ``link_F0``
(mean longitudinal link force F0); also ``fig2_half`` (1.6 F0 per side).

Run: ``python studies/fig6_creep.py [--quick] [--workers N] [--scheduler ADDR] [--out DIR] [--n N] [--seeds S]``
Writes ``results/fig6_creep/`` (``--quick``: ``results/quick/fig6_creep/``):
``runs.jsonl`` (sweep records, resumable), ``runs.csv``, ``series.csv`` (mean
strain and neck index against time), ``summary.csv`` (rates, necking,
rupture per load and F*) and ``fig6_creep.png`` (:mod:`common`). Quick: N = 100,
2 seeds, 10 s at the ``fig2`` and ``fig2_half`` loads (seconds).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

import equitissue as et
from equitissue.io.arguments import positive_int
from equitissue.plasticity import Plasticity, PlasticityError, PlasticityParams, pinned_blas_threads
from equitissue.plasticity.observers import Observers

sys.path.insert(0, str(Path(__file__).resolve().parent))
import common  # noqa: E402
from fig5_relaxation import F_STARS, LINK_TARGETS, calibrated_load, elastic_strain, stretch  # noqa: E402

NAME = "fig6_creep"
#: Fixed loads per side / F0.
FIXED = {"fig2": 3.2, "fig2_half": 1.6}
#: Simulated time (s) per load: full and quick runs (sampling every 1 s, 0.25 s at ``link_F0``).
PLAN = {"fig2": 300.0, "link_F0": 20.0, "fig2_half": 400.0}
QUICK_PLAN = {"fig2": 10.0, "fig2_half": 10.0}


def creep_scene(sheet: et.Tissue, force: float) -> tuple[et.Tissue, et.Loads, np.ndarray]:
    """Elastic equilibrium under ``force`` per side, the constant loads with
    locked rotations of the loaded stripes, and the hardened particles."""
    stretched = stretch(sheet, force)
    low, high = et.scenes.stripes(sheet)
    edges = np.concatenate([low, high])
    loads = et.scenes.uniaxial(sheet, force=force).lock_rotation(edges)
    return stretched, loads, edges


def neck_index(profile: np.ndarray) -> np.ndarray:
    """Width of the middle bins (4, 5) over that of bins 1 and 8, per sample."""
    return np.nanmean(profile[:, 4:6], axis=1) / np.nanmean(profile[:, [1, 8]], axis=1)


def task(n: int, seed: int, f_star: float, load: str, until: float, interval: float) -> dict:
    """One creep run (sweep task)."""
    sheet = et.random_sheet(n, seed=seed)
    F0 = et.force_unit(sheet)
    with pinned_blas_threads(1):
        F = calibrated_load(n, seed, LINK_TARGETS[load]) if load in LINK_TARGETS else FIXED[load]
        tissue, loads, edges = creep_scene(sheet, F * F0)
    strain0 = elastic_strain(tissue, sheet)
    t0 = time.perf_counter()
    ruptured, status = None, "ok"
    try:
        run = Plasticity(PlasticityParams(f_star=f_star * F0)).run(
            tissue, loads, until=until, seed=seed, hardened=edges, observe=Observers(interval=interval))
    except PlasticityError as err:
        run, status, ruptured = err.result, str(err), err.time
    s = run.samples
    strain = (1 + strain0) * (1 + s["strain"]) - 1
    return dict(load_per_side=F, strain0=strain0, status=status, ruptured=ruptured, time=s["time"],
                strain=strain, neck=neck_index(s["width_profile"]), width_profile=s["width_profile"],
                final_positions=run.tissue.positions[:, :2], final_links=run.tissue.links,
                events=run.n_events, wall=time.perf_counter() - t0)


def slope(t: np.ndarray, y: np.ndarray) -> float:
    """Least-squares slope of ``y`` against ``t`` (strain rate in 1/s for a strain); NaN below 3 points."""
    return float(np.polyfit(t, y, 1)[0]) if len(t) >= 3 else float("nan")


def _rates(r: dict) -> dict:
    """Per-run creep measures: early and late strain rates (fits over the first and last third),
    neck index change, final strain, end time, rupture."""
    t, e, neck = (np.asarray(r[k], float) for k in ("time", "strain", "neck"))
    third = max(len(t) // 3, 3)
    return dict(rate_early=slope(t[:third], e[:third]), rate_late=slope(t[-third:], e[-third:]),
                neck_change=float(neck[-1] / neck[0]), final_strain=float(e[-1]), end=float(t[-1]),
                ruptured=r["ruptured"] is not None)


def _summary_row(load: str, fs: float, runs: list[dict]) -> dict:
    """Summary row of one (load, F*): means and spreads of :func:`_rates` over the runs."""
    per_run = [_rates(r) for r in runs]
    col = lambda k: np.array([x[k] for x in per_run], float)  # noqa: E731
    acc = col("rate_late") / col("rate_early")
    return dict(load=load, f_star=fs, runs=len(runs), load_per_side=float(runs[0]["load_per_side"]),
                strain0=float(np.mean([r["strain0"] for r in runs])),
                rate_early_mean=float(col("rate_early").mean()), rate_early_std=float(col("rate_early").std(ddof=1)),
                acceleration_mean=float(np.nanmean(acc)), acceleration_std=float(np.nanstd(acc, ddof=1)),
                neck_change_mean=float(col("neck_change").mean()),
                neck_change_std=float(col("neck_change").std(ddof=1)),
                ruptured=int(col("ruptured").sum()), end_time_mean=float(col("end").mean()),
                final_strain_mean=float(col("final_strain").mean()),
                events_mean=float(np.mean([r["events"] for r in runs])),
                wall_mean_s=float(np.mean([r["wall"] for r in runs])))


def analyse(records: list[dict], loads: list[str]) -> tuple[list[dict], list[dict]]:
    """Creep measures per (load, F*) and the mean series.

    Parameters
    ----------
    records : list of dict
        Sweep records of :func:`task`.
    loads : list of str
        Loads to analyse, in order.

    Returns
    -------
    rows, series : list of dict
        One summary row per (load, F*) (``summary.csv``); mean +- std of the strain and of
        the neck index at each sample time up to the shortest run (``series.csv``).
    """
    rows, series = [], []
    for load in loads:
        for fs in F_STARS:
            runs = [r["result"] for r in records if r["params"]["load"] == load and r["params"]["f_star"] == fs]
            rows.append(_summary_row(load, fs, runs))
            m = min(len(r["time"]) for r in runs)
            E = np.array([r["strain"][:m] for r in runs], float)
            N = np.array([r["neck"][:m] for r in runs], float)
            for k in range(m):
                series.append(dict(load=load, f_star=fs, time=float(runs[0]["time"][k]),
                                   strain_mean=E[:, k].mean(), strain_std=E[:, k].std(ddof=1),
                                   neck_mean=N[:, k].mean(), neck_std=N[:, k].std(ddof=1)))
    return rows, series


def _last_state(ax, records: list[dict], load: str) -> None:
    """The longest run's last configuration (before rupture)."""
    from matplotlib.collections import LineCollection

    pick = max((r for r in records if r["params"]["load"] == load), key=lambda r: r["result"]["time"][-1])
    last, p = pick["result"], pick["params"]
    pos, links = np.asarray(last["final_positions"]), np.asarray(last["final_links"], int)
    ax.add_collection(LineCollection(pos[links], lw=0.5, color="k"))
    ax.plot(pos[:, 0], pos[:, 1], ".", ms=2)
    ax.set_aspect("equal")
    ax.set_title(f"last state before rupture, F* = {p['f_star']:.2f} F0, seed {p['seed']}, "
                 f"t = {last['time'][-1]:.0f} s, strain {last['strain'][-1]:.2f}", fontsize=9)


def figure(records: list[dict], loads: list[str]):
    """Strain, neck index and the last configuration, one row per load (returned)."""
    plt = common.pyplot()
    shown = [x for x in loads if x != "link_F0"]  # link_F0 ruptures at once: nothing to plot
    fig, axes = plt.subplots(len(shown), 3, figsize=(16, 4.5 * len(shown)), squeeze=False)
    colours = ("tab:red", "tab:green", "tab:blue")
    for row, load in zip(axes, shown, strict=True):
        for fs, colour in zip(F_STARS, colours, strict=True):
            runs = [r["result"] for r in records if r["params"]["load"] == load and r["params"]["f_star"] == fs]
            for i, r in enumerate(runs):
                kw = dict(label=f"F* = {fs:.2f} F0") if i == 0 else {}
                row[0].plot(r["time"], r["strain"], color=colour, lw=0.9, **kw)
                row[1].plot(r["time"], r["neck"], color=colour, lw=0.9, **kw)
        row[0].set(xlabel="t (s)", ylabel="strain", title=f"creep, load {load} ({FIXED.get(load, '?')} F0 per side)")
        row[1].set(xlabel="t (s)", ylabel="neck index (middle / off-edge width)")
        row[0].legend(fontsize=8)
        _last_state(row[2], records, load)
    fig.tight_layout()
    return fig


def grid(quick: bool, n: int | None = None, seeds: int | None = None) -> list[dict]:
    """Sweep points: every load of the plan x F* x seed (quick: N = 100, 2 seeds, 10 s)."""
    n = n or (100 if quick else 400)
    seeds = seeds or (2 if quick else 3)
    plan = QUICK_PLAN if quick else PLAN
    return [dict(n=n, seed=s, f_star=fs, load=load, until=until, interval=0.25 if load == "link_F0" else 1.0)
            for load, until in plan.items() for fs in F_STARS for s in range(1, seeds + 1)]


def run(quick: bool = False, out: Path | None = None, *, scheduler=None, workers: int | None = None,
        quiet: bool = False, n: int | None = None, seeds: int | None = None) -> dict:
    """Run the study (:mod:`common` outputs).

    Parameters
    ----------
    quick : bool
        N = 100, 2 seeds, 10 s at the ``fig2`` and ``fig2_half`` loads (seconds).
    out : Path, optional
        Output folder (default ``results/fig6_creep/``, quick ``results/quick/fig6_creep/``).
    scheduler, workers, quiet
        Sweep options (:func:`equitissue.sweep.run_sweep`).
    n, seeds : int, optional
        Sheet size and seeds per group (default 400 and 3; quick 100 and 2).

    Returns
    -------
    dict
        ``records``, ``rows`` (creep measures per load and F*), ``series``, and ``out``,
        ``png``, ``files``, ``wall_time``.
    """
    study = common.Study(NAME, quick, out)
    loads = list(QUICK_PLAN if quick else PLAN)
    records = study.sweep(task, grid(quick, n, seeds), scheduler=scheduler, workers=workers, quiet=quiet)
    rows, series = analyse(records, loads)
    study.table(series, "series")
    study.table(rows, "summary")
    study.figure(figure(records, loads), dpi=130)
    return study.result(records=records, rows=rows, series=series)


def main(argv: list[str] | None = None) -> dict:
    """Command line: the common options and ``--n``, ``--seeds``; prints the summary."""
    parser = common.parser(__doc__)
    parser.add_argument("--n", type=positive_int, default=None, help="particles (default 400, quick 100)")
    parser.add_argument("--seeds", type=positive_int, default=None, help="seeds per group (default 3, quick 2)")
    args = parser.parse_args(argv)
    res = run(**common.sweep_options(args), n=args.n, seeds=args.seeds)
    common.print_rows(res["rows"], 4)
    common.print_done(res)
    return res


if __name__ == "__main__":
    main()
