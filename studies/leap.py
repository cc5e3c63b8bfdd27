"""Work-precision of leap mode: Figs. 5 and 8 statistics against exact Gillespie.

Leap mode (``Plasticity.run(..., leap=eps)``, :mod:`equitissue.plasticity.leap`)
applies a window of link events per re-equilibration. For each ``eps`` (and
``None``, the exact algorithm) the same seeds are run on two scenes:

* Fig. 8 (free sheet, isotropic plasticity, positions every second;
  :mod:`fig8_autocorrelation`): the correlation time ``tau_v`` of ``C_t``
  (eq ``Ct``) and ``C_r(v, r = 1)`` (eq ``Cr``) for the velocity lag
  ``Delta t`` (10 s; quick 2 s), and the rms speed;
* Fig. 5 (stretched sheet held by clamps at the ``fig2`` load, 3.2 F0 per
  side, ``F* = F0/3``; :mod:`fig5_relaxation`): the plateau ``p`` and time
  ``tau`` of ``p + (1 - p) exp(-t/tau)`` fitted to each run's held force.

Per ``eps`` and statistic: the mean over seeds and its standard error, the
difference from the exact mean and the combined standard error of that
difference (``agree``: the difference is within two of them), the mean wall
time per run and the events per equilibrium.

Run: ``python studies/leap.py [--quick] [--out DIR] [--n N] [--seeds S] [--until8 T] [--until5 T]
[--eps E ...] [--scenes fig8 fig5] [--hops K] [--defer] [--big N] [--stale-bench N [--repeat R]]``
Writes ``results/leap/`` (``--quick``: ``results/quick/leap/``): ``runs.jsonl``
(one record per run, reused by a rerun), ``runs.csv``, ``summary.csv`` and
``leap.png`` (wall time per run against the error of each statistic).
``--big N``: the Fig. 8 scene at N cells in leap mode (``--eps``, default
:data:`DEFAULT_EPS`) for ``--until8`` s (default 600), checkpointed in
``big_n<N>_eps<eps>/`` and resumed if interrupted; prints its wall time.
``--stale-bench N [--repeat R]``: from that run's final sheet (``--defer``), leap windows with and
without the kept factor's first step (``PlasticityParams.stale_steps``), alternately, R runs each
of ``--until8`` s (default 3): ms and factorisations per window; quick: a 300-cell stand-in.
Quick: N = 100, 2 seeds, eps 0.5, 10 s (Fig. 8) and 2 s (Fig. 5).
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

import equitissue as et
from equitissue.io.arguments import non_negative_int, positive_finite, positive_int
from equitissue.plasticity import Plasticity, PlasticityParams, PlasticRun
from equitissue.plasticity.observers import Observers

sys.path.insert(0, str(Path(__file__).resolve().parent))
import common  # noqa: E402
import fig5_relaxation  # noqa: E402
import fig8_autocorrelation  # noqa: E402

NAME = "leap"
EPS = (0.1, 0.2, 0.4)
QUICK_EPS = (0.5,)
#: The eps this study recommends (agrees with exact Gillespie within the error bars at N = 1100).
DEFAULT_EPS = 0.2
#: Statistics per scene (keys of the run records).
STATS = {"fig8": ("tau_v", "Cr_v_at_r1", "speed_rms"), "fig5": ("plateau", "tau")}


def fig8_run(n: int, seed: int, eps: float | None, until: float, lag: float, hops: int = 2,
             conflicts: str = "end") -> dict:
    """One Fig. 8 run (free sheet): its ``C_t``/``C_r`` statistics for the lag ``lag`` (s), cost."""
    sheet = et.random_sheet(n, seed=seed)
    t0 = time.perf_counter()
    run = Plasticity(PlasticityParams()).run(sheet, until=until, seed=seed, observe=Observers(interval=1.0),
                                             progress=False, leap=eps, leap_hops=hops, leap_conflicts=conflicts)
    wall = time.perf_counter() - t0
    s = run.samples
    row, _, _ = fig8_autocorrelation._lag_row(s["positions"][:, :, :2], s["time"], lag)
    return dict(tau_v=row["tau_v"], Cr_v_at_r1=row["Cr_v_at_r1"], speed_rms=row["speed_rms"], wall=wall,
                events=run.n_events, steps=run.n_steps)


def fig5_run(n: int, seed: int, eps: float | None, until: float, hops: int = 2, conflicts: str = "end") -> dict:
    """One Fig. 5 run (clamped at the ``fig2`` load, ``F* = F0/3``): fitted plateau and tau, cost."""
    tissue, loads, _ = fig5_relaxation.scene(n, seed, "fig2")
    params = PlasticityParams(f_star=et.force_unit(tissue) / 3.0)
    t0 = time.perf_counter()
    run = Plasticity(params).run(tissue, loads, until=until, seed=seed,
                                 observe=Observers(interval=until / 40.0, positions=False), progress=False, leap=eps,
                                 leap_hops=hops, leap_conflicts=conflicts)
    wall = time.perf_counter() - t0
    s = run.samples
    held = s["group_force"][:, 1, 0]
    plateau, tau, _, _ = fig5_relaxation.fit(s["time"], held / held[0])
    return dict(plateau=plateau, tau=tau, wall=wall, events=run.n_events, steps=run.n_steps)


def big_run(out: Path, n: int, until: float, eps: float, hops: int = 2, quiet: bool = False,
            conflicts: str = "end") -> dict:
    """The Fig. 8 scene at ``n`` cells in leap mode for ``until`` s, checkpointed (resumed if interrupted).

    Parameters
    ----------
    out : Path
        Study folder; the run goes to ``big_n<n>_eps<eps>/`` (``checkpoint.npz``, ``run/``).
    n : int
        Particles.
    until : float
        Simulated time, s.
    eps : float
        Leap tolerance.
    hops : int
        Leap exclusion radius.
    quiet : bool
        No progress bar.
    conflicts : str
        ``leap_conflicts`` (``"defer"``: the folder gets a ``_defer`` suffix).

    Returns
    -------
    dict
        ``n``, ``until``, ``eps``, ``time`` reached, ``events``, ``steps``, ``wall`` (s, this
        call), ``wall_total`` (s, all calls: the run's statistics), the load average at the end.
    """
    folder = out / (f"big_n{n}_eps{eps:g}" + ("" if conflicts == "end" else f"_{conflicts}"))
    folder.mkdir(parents=True, exist_ok=True)
    ck, res = folder / "checkpoint.npz", folder / "run"
    t0 = time.perf_counter()
    show = False if quiet else None
    if ck.exists():
        run = Plasticity.resume(ck, until=until, out=res, progress=show)
    else:
        sheet = et.random_sheet(n, seed=1)
        run = Plasticity(PlasticityParams()).run(sheet, until=until, seed=1, observe=Observers(interval=1.0),
                                                 checkpoint=ck, checkpoint_every=10**9, checkpoint_seconds=120.0,
                                                 out=res, progress=show, leap=eps, leap_hops=hops,
                                                 leap_conflicts=conflicts)
    return dict(n=n, until=until, eps=eps, hops=hops, conflicts=conflicts, time=run.time, events=run.n_events,
                steps=run.n_steps,
                wall=time.perf_counter() - t0, wall_total=run.stats.get("wall_time", float("nan")),
                load=os.getloadavg()[0])


def stale_bench(out: Path, n: int, until: float, repeat: int, quick: bool = False) -> list[dict]:
    """Leap windows with and without the kept factor's first step (``stale_steps``), alternately.

    Both settings run the Fig. 8 scene in leap mode (eps :data:`DEFAULT_EPS`, deferred conflicts)
    for ``until`` s from the same remodelled sheet: the final state of ``--big n`` in ``out``
    (run that first), or, quick, a fresh 300-cell sheet with 30 times the paper's link rates (so
    that windows hold more link changes than the Woodbury correction takes).

    Parameters
    ----------
    out : Path
        Study folder (holds ``big_n<n>_eps<eps>_defer/run/``).
    n : int
        Particles of that big run.
    until : float
        Simulated time per run, s.
    repeat : int
        Runs per setting (alternating).
    quick : bool
        The small stand-in instead of the big run's sheet.

    Returns
    -------
    list of dict
        Per setting: runs, windows, events per window, ms per window (min, median, max),
        factorisations, stale steps and factorisation ms per window (medians), events per wall s.

    Raises
    ------
    FileNotFoundError
        Not quick, and the big run's final state is not there.
    """
    rates = dict(removal_rate=0.5, insertion_rate=15.0) if quick else {}
    if quick:
        sheet = et.random_sheet(300, seed=1)
    else:
        final = out / f"big_n{n}_eps{DEFAULT_EPS:g}_defer" / "run"
        if not (final / "run.json").exists():
            raise FileNotFoundError(f"{final}: no final state; run `studies/leap.py --big {n} --defer` first")
        sheet = PlasticRun.load(final).tissue
    runs: dict[bool, list[dict]] = {False: [], True: []}
    for _ in range(repeat):
        for stale in (False, True):
            t0 = time.perf_counter()
            r = Plasticity(PlasticityParams(stale_steps=stale, **rates)).run(
                sheet, until=until, seed=1, leap=DEFAULT_EPS, leap_conflicts="defer", progress=False)
            wall = time.perf_counter() - t0
            st = r.stats
            runs[stale].append(dict(wall=wall, windows=r.n_steps, events=r.n_events,
                                    factorizations=st["factorizations_per_step"], stale=st["stale_steps_per_step"],
                                    factor_ms=1e3 * st["phase_wall_per_step"].get("newton_factorization", 0.0)))
    rows = []
    for stale, rs in runs.items():
        ms = np.array([1e3 * x["wall"] / x["windows"] for x in rs])
        rows.append(dict(stale_steps=stale, runs=len(rs), windows=rs[0]["windows"],
                         events_per_window=rs[0]["events"] / rs[0]["windows"],
                         ms_per_window_min=float(ms.min()), ms_per_window_median=float(np.median(ms)),
                         ms_per_window_max=float(ms.max()),
                         factorizations_per_window=float(np.median([x["factorizations"] for x in rs])),
                         stale_steps_per_window=float(np.median([x["stale"] for x in rs])),
                         factorization_ms_per_window=float(np.median([x["factor_ms"] for x in rs])),
                         events_per_s=float(np.median([x["events"] / x["wall"] for x in rs])),
                         load=os.getloadavg()[0]))
    return rows


def _key(rec: dict) -> str:
    if rec["eps"] is None:
        return f"{rec['scene']}/None/{rec['seed']}"
    hops, conflicts = rec.get("hops", 2), rec.get("conflicts", "end")
    return (f"{rec['scene']}/{rec['eps']}/{rec['seed']}" + ("" if hops == 2 else f"/hops{hops}")
            + ("" if conflicts == "end" else f"/{conflicts}"))


def simulate(study: common.Study, plan: list[dict], quiet: bool) -> list[dict]:
    """Run every planned case not yet in ``runs.jsonl`` (appended one by one); all records."""
    path = study.path("runs.jsonl")
    done = {}
    if path.exists():
        for line in path.read_text().splitlines():
            rec = json.loads(line)
            done[_key(rec)] = rec
    for case in plan:
        key = _key(case)
        if key in done:
            continue
        if case["scene"] == "fig8":
            rec = fig8_run(case["n"], case["seed"], case["eps"], case["until"], case["lag"], case["hops"],
                           case["conflicts"])
        else:
            rec = fig5_run(case["n"], case["seed"], case["eps"], case["until"], case["hops"], case["conflicts"])
        rec = {**case, **rec}
        done[key] = rec
        with path.open("a") as f:
            f.write(json.dumps(rec) + "\n")
        if not quiet:
            print(f"{key}: {rec['events']} events, {rec['steps']} steps, {rec['wall']:.1f} s", flush=True)
    return [done[_key(c)] for c in plan]


def _mean_se(values: list[float]) -> tuple[float, float]:
    v = np.asarray([x for x in values if math.isfinite(x)], float)
    if len(v) == 0:
        return math.nan, math.nan
    return float(v.mean()), float(v.std(ddof=1) / math.sqrt(len(v))) if len(v) > 1 else math.nan


def _mode(rec: dict) -> tuple:
    """``(eps, hops, conflicts)`` of a run record (the exact runs: ``(None, 2, "end")``)."""
    if rec["eps"] is None:
        return None, 2, "end"
    return rec["eps"], rec.get("hops", 2), rec.get("conflicts", "end")


def analyse(records: list[dict]) -> list[dict]:
    """One row per (scene, eps, statistic): mean, standard error, difference from exact, cost.

    Parameters
    ----------
    records : list of dict
        Run records of :func:`simulate`.

    Returns
    -------
    list of dict
        ``summary.csv`` rows; ``agree`` is |mean - exact| <= 2 combined standard errors.
    """
    rows = []
    for scene, stats in STATS.items():
        recs = [r for r in records if r["scene"] == scene]
        if not recs:
            continue
        exact = [r for r in recs if r["eps"] is None]
        modes = sorted({_mode(r) for r in recs}, key=lambda m: (-1.0 if m[0] is None else m[0], m[1], m[2]))
        for eps, hops, conflicts in modes:
            group = [r for r in recs if _mode(r) == (eps, hops, conflicts)]
            wall = float(np.mean([r["wall"] for r in group]))
            per_eq = float(np.mean([r["events"] / max(r["steps"], 1) for r in group]))
            for stat in stats:
                m, se = _mean_se([r[stat] for r in group])
                mx, sex = _mean_se([r[stat] for r in exact])
                diff, comb = m - mx, math.hypot(se, sex)
                rows.append(dict(scene=scene, eps="exact" if eps is None else eps, hops=hops, conflicts=conflicts,
                                 stat=stat,
                                 runs=len(group),
                                 mean=m, se=se, exact=mx, diff=diff, diff_se=comb,
                                 agree=bool(abs(diff) <= 2 * comb) if math.isfinite(comb) else None,
                                 wall_per_run=wall, events_per_equilibrium=per_eq,
                                 events_per_run=float(np.mean([r["events"] for r in group]))))
    return rows


def figure(rows: list[dict]):
    """Wall time per run against |difference from exact| (relative, with 2 SE bars), per statistic."""
    plt = common.pyplot()
    stats = [(sc, st) for sc, sts in STATS.items() for st in sts if any(r["stat"] == st for r in rows)]
    fig, axes = plt.subplots(1, max(len(stats), 1), figsize=(3.2 * max(len(stats), 1), 3.2), squeeze=False)
    for ax, (scene, stat) in zip(axes[0], stats, strict=False):
        sel = [r for r in rows if r["scene"] == scene and r["stat"] == stat]
        for r in sel:
            scale = abs(r["exact"]) or 1.0
            ax.errorbar(abs(r["diff"]) / scale, r["wall_per_run"], xerr=2 * r["diff_se"] / scale, fmt="o")
            ax.annotate(str(r["eps"]), (abs(r["diff"]) / scale, r["wall_per_run"]), fontsize=7)
        ax.set(xlabel=f"|{stat} - exact| / exact", ylabel="wall s per run", title=f"{scene}: {stat}")
    fig.tight_layout()
    return fig


def plan(quick: bool, n: int | None, seeds: int | None, until8: float | None, until5: float | None,
         eps: tuple | None, scenes: tuple, hops: int = 2, conflicts: str = "end") -> list[dict]:
    """The cases: every scene x (exact, eps...) x seed."""
    n = n or (100 if quick else 1100)
    seeds = seeds or (2 if quick else 3)
    eps = tuple(eps or (QUICK_EPS if quick else EPS))
    lag = 2.0 if quick else 10.0
    cases = []
    for scene in scenes:
        until = (until8 or (10.0 if quick else 60.0)) if scene == "fig8" else (until5 or (2.0 if quick else 40.0))
        for e in (None, *eps):
            for s in range(1, seeds + 1):
                cases.append(dict(scene=scene, n=n, seed=s, eps=e, until=until, lag=lag, hops=hops,
                                  conflicts=conflicts))
    return cases


def run(quick: bool = False, out: Path | None = None, *, n: int | None = None, seeds: int | None = None,
        until8: float | None = None, until5: float | None = None, eps: tuple | None = None,
        scenes: tuple = ("fig8", "fig5"), hops: int = 2, conflicts: str = "end", quiet: bool = False) -> dict:
    """Run (or reuse) the cases and analyse them (:mod:`common` outputs).

    Parameters
    ----------
    quick : bool
        N = 100, 2 seeds, eps 0.5, 10 s / 2 s instead of N = 1100, 3 seeds, eps 0.1, 0.2, 0.4, 60 s / 40 s.
    out : Path, optional
        Output folder (default ``results/leap/``, quick ``results/quick/leap/``).
    n, seeds : int, optional
        Particles and seeds per case.
    until8, until5 : float, optional
        Simulated time of the Fig. 8 and Fig. 5 runs, s.
    eps : tuple of float, optional
        Leap tolerances (the exact algorithm is always run too).
    scenes : tuple of str
        ``"fig8"`` and/or ``"fig5"``.
    hops : int
        Leap exclusion radius (``leap_hops``) of the leap runs.
    conflicts : str
        ``leap_conflicts`` of the leap runs (``"end"`` or ``"defer"``).
    quiet : bool
        No per-run lines.

    Returns
    -------
    dict
        ``rows`` (summary), ``records`` and ``out``, ``png``, ``files``, ``wall_time``.
    """
    study = common.Study(NAME, quick, out)
    records = simulate(study, plan(quick, n, seeds, until8, until5, eps, tuple(scenes), hops, conflicts),
                       quiet)
    rows = analyse(records)
    study.table([{k: v for k, v in r.items()} for r in records], "runs")
    study.table(rows, "summary")
    study.figure(figure(rows), dpi=130)
    return study.result(rows=rows, records=records)


def main(argv: list[str] | None = None) -> dict:
    """Command line (module docstring); prints the summary."""
    parser = common.parser(__doc__, sweep=False)
    parser.add_argument("--n", type=positive_int, default=None, help="particles (default 1100, quick 100)")
    parser.add_argument("--seeds", type=positive_int, default=None, help="seeds per case (default 3, quick 2)")
    parser.add_argument("--until8", type=positive_finite, default=None, help="Fig. 8 simulated time, s (default 60)")
    parser.add_argument("--until5", type=positive_finite, default=None, help="Fig. 5 simulated time, s (default 40)")
    parser.add_argument("--eps", type=positive_finite, nargs="+", default=None, help="leap tolerances")
    parser.add_argument("--scenes", nargs="+", default=["fig8", "fig5"], choices=["fig8", "fig5"])
    parser.add_argument("--hops", type=non_negative_int, default=2, help="leap exclusion radius, link hops (default 2)")
    parser.add_argument("--defer", action="store_true",
                        help="leap runs with leap_conflicts='defer' (a conflict does not end the window)")
    parser.add_argument("--big", type=positive_int, default=None,
                        help="instead: the Fig. 8 scene at this many cells in leap mode (--until8, one --eps)")
    parser.add_argument("--stale-bench", type=positive_int, default=None, metavar="N",
                        help="instead: leap windows with and without the kept factor's first step, alternately, "
                             "from the final sheet of --big N --defer (--until8, default 3 s; --repeat)")
    parser.add_argument("--repeat", type=positive_int, default=3, help="runs per setting of --stale-bench (default 3)")
    args = parser.parse_args(argv)
    if args.stale_bench is not None:
        rows = stale_bench(common.output_dir(NAME, args.quick, args.out), args.stale_bench, args.until8 or 3.0,
                           args.repeat, args.quick)
        common.print_rows(rows, 4)
        return rows
    if args.big is not None:
        eps = args.eps[0] if args.eps else DEFAULT_EPS
        row = big_run(common.output_dir(NAME, args.quick, args.out), args.big, args.until8 or 600.0, eps, args.hops,
                      conflicts="defer" if args.defer else "end")
        common.print_rows([row], 4)
        return row
    res = run(**common.sweep_options(args), n=args.n, seeds=args.seeds, until8=args.until8, until5=args.until5,
              eps=None if args.eps is None else tuple(args.eps), scenes=tuple(args.scenes), hops=args.hops,
              conflicts="defer" if args.defer else "end")
    common.print_rows(res["rows"], 4)
    common.print_done(res)
    return res


if __name__ == "__main__":
    main()
