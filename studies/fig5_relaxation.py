"""Fig. 5: relaxation of the force needed to hold a stretched sample.

Scene (paper, "Relaxation of mechanical tension"): a random sheet is
stretched by the uniaxial load of eq ``uniax`` to elastic equilibrium, then
both loaded stripes are held by springs ``k0 = 10 k3`` at their stretched
positions (eq ``fix1``, :func:`equitissue.scenes.clamp`). Plasticity
(Gillespie link removal/insertion, paper defaults, :mod:`equitissue.plasticity`)
then runs; the held force is the summed x-reaction of the right clamp,
normalised by its value at t = 0. Three ``F*`` values, several seeds each;
``f(t) = p + (1 - p) exp(-t / tau)`` is fitted to each run and to the mean.
Link-length isotropy: mean length of links within 45 degrees of x over that
of the others.

Three loads:

* ``link_F0``: the paper's sentence "external forces that pulled
  longitudinal links with an average force of F0": the total force per side
  is calibrated so that the mean axial force ``k3 (d - ell)`` of links within
  30 degrees of x, between the stripes, is ``F0`` (a strain of ~175%).
* ``fig2``: ``F = 3.2 F0`` per side, the largest load of the paper's elastic
  study (Fig. 2), whose stretched configuration Fig. 5 starts from.
* ``link_F0/3``: calibrated to a mean longitudinal link force ``F0/3``
  (the paper's ``F*``), between the two.

The stretched state is followed from the unloaded sheet in load steps of at
most 2.5 F0, halved after a failed solve (:func:`equitissue.solvers.stepping.follow`).

Run: ``python studies/fig5_relaxation.py [--quick] [--workers N] [--scheduler ADDR] [--out DIR] [--n N] [--seeds S]``
Writes ``results/fig5_relaxation/`` (``--quick``: ``results/quick/fig5_relaxation/``):
``runs.jsonl`` (sweep records, resumable), ``runs.csv``, ``series.csv`` (mean held
force and isotropy against time), ``summary.csv`` (fits per load and F*) and
``fig5_relaxation.png`` (:mod:`common`). Quick: N = 100, 2 seeds, 10 s at the
``fig2`` load and 1 s at ``link_F0`` (seconds).
"""

from __future__ import annotations

import functools
import sys
import time
from pathlib import Path

import numpy as np
from scipy.optimize import brentq, curve_fit

import equitissue as et
from equitissue.io.arguments import positive_int
from equitissue.plasticity import Plasticity, PlasticityError, PlasticityParams, pinned_blas_threads
from equitissue.plasticity.observers import Observers
from equitissue.solvers.stepping import follow

sys.path.insert(0, str(Path(__file__).resolve().parent))
import common  # noqa: E402

NAME = "fig5_relaxation"
F_STARS = (0.2, 1.0 / 3.0, 0.5)  # F*/F0; the paper's plastic studies use 1/3
#: Calibrated loads: mean longitudinal link force / F0.
LINK_TARGETS = {"link_F0": 1.0, "link_F0/3": 1.0 / 3.0}
#: Simulated time and sampling interval (s) per load: full and quick runs.
PLAN = {"fig2": (150.0, 1.0), "link_F0/3": (60.0, 0.5), "link_F0": (20.0, 0.25)}
QUICK_PLAN = {"fig2": (10.0, 0.5), "link_F0": (1.0, 0.25)}
#: Largest load step of the elastic stretch, in F0.
MAX_LOAD_STEP = 2.5


def longitudinal_force(tissue: et.Tissue, reference: et.Tissue) -> float:
    """Mean axial force ``k3 (d - ell)`` of links within 30 degrees of x whose
    midpoints lie between the loaded stripes (stripes of ``reference``)."""
    low, high = et.scenes.stripes(reference)
    a, b = tissue.links[:, 0], tissue.links[:, 1]
    d = tissue.positions[b] - tissue.positions[a]
    length = np.linalg.norm(d, axis=1)
    mid = 0.5 * (tissue.positions[a, 0] + tissue.positions[b, 0])
    inside = (mid > tissue.positions[low, 0].max()) & (mid < tissue.positions[high, 0].min())
    along = np.abs(d[:, 0]) > np.cos(np.pi / 6) * length
    sel = inside & along
    return float((tissue.k3[sel] * (length[sel] - tissue.rest_length[sel])).mean())


def stretch(sheet: et.Tissue, force: float) -> et.Tissue:
    """Elastic equilibrium under the uniaxial load ``force`` per side (eq ``uniax``).

    Followed from the unloaded ``sheet`` in equal load steps of at most
    ``MAX_LOAD_STEP`` F0, each halved after a failed solve
    (:func:`equitissue.solvers.stepping.follow`), one Workspace throughout.

    Parameters
    ----------
    sheet : Tissue
        The unloaded sheet (its stripes carry the load).
    force : float
        Total force per side, model units (``F0 = k3 d0``).

    Returns
    -------
    Tissue
        The stretched equilibrium.

    Raises
    ------
    ConvergenceError
        The path stalled (a step below 1/32 of the first did not converge).
    """
    if force <= 0:
        return sheet.copy()
    ws = et.Workspace()
    step = 1.0 / np.ceil(force / (MAX_LOAD_STEP * et.force_unit(sheet)))
    path = follow(lambda state, s: et.equilibrate(state, et.scenes.uniaxial(sheet, force=s * force), workspace=ws),
                  sheet, first=step, max_step=step, min_step=step / 32)
    if not path.converged:
        raise et.ConvergenceError(f"stretch to {force:g} stalled at {path.reached:.3f} of the load", path.result)
    return path.state


def calibrated_force(sheet: et.Tissue, target: float = 1.0) -> float:
    """Load per side (in units of F0) giving a mean longitudinal link force ``target * F0``."""
    F0 = et.force_unit(sheet)
    return brentq(lambda f: longitudinal_force(stretch(sheet, f * F0), sheet) - target * F0, 5.0, 120.0,
                  xtol=0.05)


@functools.lru_cache(maxsize=64)
def calibrated_load(n: int, seed: int, target: float) -> float:
    """:func:`calibrated_force` on ``random_sheet(n, seed)``, one BLAS thread, cached per process
    (every F* run of the same sheet needs it; a pure function of its arguments)."""
    with pinned_blas_threads(1):
        return calibrated_force(et.random_sheet(n, seed=seed), target)


def elastic_strain(stretched: et.Tissue, sheet: et.Tissue) -> float:
    """Change of the distance between the mean x of the two stripes of ``sheet``."""
    low, high = et.scenes.stripes(sheet)
    sep = lambda t: t.positions[high, 0].mean() - t.positions[low, 0].mean()  # noqa: E731
    return float(sep(stretched) / sep(sheet) - 1.0)


def scene(n: int, seed: int, load: str) -> tuple[et.Tissue, et.Loads, dict]:
    """Stretched and clamped sheet: (tissue, clamp loads, info) with the load
    per side, mean longitudinal link force (both / F0) and the elastic strain."""
    sheet = et.random_sheet(n, seed=seed)
    F0 = et.force_unit(sheet)
    with pinned_blas_threads(1):
        F = calibrated_load(n, seed, LINK_TARGETS[load]) if load in LINK_TARGETS else 3.2
        stretched = stretch(sheet, F * F0)
    info = dict(load_per_side=F, mean_longitudinal_force=longitudinal_force(stretched, sheet) / F0,
                strain0=elastic_strain(stretched, sheet))
    return stretched, et.scenes.clamp(stretched), info


def task(n: int, seed: int, f_star: float, load: str, until: float, interval: float) -> dict:
    """One relaxation run (sweep task)."""
    tissue, loads, info = scene(n, seed, load)
    F0 = et.force_unit(tissue)
    params = PlasticityParams(f_star=f_star * F0)
    t0 = time.perf_counter()
    status = "ok"
    try:
        run = Plasticity(params).run(tissue, loads, until=until, seed=seed,
                                     observe=Observers(interval=interval, positions=False))
    except PlasticityError as err:
        run, status = err.result, f"stopped: {err}"
    s = run.samples
    held = s["group_force"][:, 1, 0]
    return dict(**info, status=status, time=s["time"], held=held / held[0],
                held0=float(held[0]), isotropy=s["link_length_par"] / s["link_length_perp"],
                n_links=s["n_links"], events=run.n_events, wall=time.perf_counter() - t0,
                newton_iterations=run.stats["newton_iterations_per_step"])


def decay(t, p, tau):
    """Held force relative to t = 0: ``p + (1 - p) exp(-t / tau)`` (plateau ``p``, time ``tau`` in s)."""
    return p + (1 - p) * np.exp(-t / tau)


def fit(t: np.ndarray, y: np.ndarray) -> tuple[float, float, float, float]:
    """``(plateau, tau, plateau_err, tau_err)`` of :func:`decay` (NaN if the fit fails)."""
    ok = np.isfinite(y)
    try:
        popt, pcov = curve_fit(decay, t[ok], y[ok], p0=(0.1, 20.0), bounds=([-0.5, 0.01], [1.0, 1e4]))
        err = np.sqrt(np.diag(pcov))
        return float(popt[0]), float(popt[1]), float(err[0]), float(err[1])
    except (RuntimeError, ValueError):
        return (float("nan"),) * 4


def _group(records: list[dict], load: str, fs: float) -> tuple[list[dict], list[dict]]:
    """Runs of one (load, F*): those that finished and all started (a run stopped by a failed solve
    is left out unless every run stopped)."""
    every = [r["result"] for r in records if r["params"]["load"] == load and r["params"]["f_star"] == fs]
    return [r for r in every if r["status"] == "ok"] or every, every


def _fits(load: str, fs: float, runs: list[dict], every: list[dict], t, H, I) -> dict:
    """Summary row of one group: decay fits to the runs and to their mean, isotropy, cost."""
    fits = np.array([fit(t, h) for h in H])
    p, tau, dp, dtau = fit(t, H.mean(0))
    mean = lambda key: float(np.mean([r[key] for r in runs]))  # noqa: E731
    return dict(
        load=load, f_star=fs, runs=len(runs), runs_started=len(every), load_per_side=mean("load_per_side"),
        longitudinal_force=mean("mean_longitudinal_force"), strain0=mean("strain0"),
        tau_mean_fit=tau, tau_mean_fit_err=dtau, plateau_mean_fit=p, plateau_mean_fit_err=dp,
        tau_runs_mean=float(np.nanmean(fits[:, 1])), tau_runs_std=float(np.nanstd(fits[:, 1], ddof=1)),
        plateau_runs_mean=float(np.nanmean(fits[:, 0])), plateau_runs_std=float(np.nanstd(fits[:, 0], ddof=1)),
        isotropy_start=float(I[:, 0].mean()), isotropy_end=float(I[:, -5:].mean()),
        isotropy_end_std=float(I[:, -5:].mean(1).std(ddof=1)), events_mean=mean("events"),
        wall_mean_s=mean("wall"), stopped=sum(r["status"] != "ok" for r in every))


def analyse(records: list[dict], loads: list[str]) -> tuple[list[dict], list[dict]]:
    """Fits per (load, F*) and the mean series.

    Parameters
    ----------
    records : list of dict
        Sweep records of :func:`task`.
    loads : list of str
        Loads to analyse, in order.

    Returns
    -------
    rows, series : list of dict
        One summary row per (load, F*) (``summary.csv``); mean +- std of the held force and
        of the isotropy at each sample time (``series.csv``).
    """
    rows, series = [], []
    for load in loads:
        for fs in F_STARS:
            runs, every = _group(records, load, fs)
            m = min(len(r["held"]) for r in runs)
            t = np.asarray(runs[0]["time"][:m])
            H = np.array([r["held"][:m] for r in runs], float)
            I = np.array([r["isotropy"][:m] for r in runs], float)
            rows.append(_fits(load, fs, runs, every, t, H, I))
            for k, tk in enumerate(t):
                series.append(dict(load=load, f_star=fs, time=float(tk), held_mean=float(H[:, k].mean()),
                                   held_std=float(H[:, k].std(ddof=1)), isotropy_mean=float(I[:, k].mean()),
                                   isotropy_std=float(I[:, k].std(ddof=1))))
    return rows, series


def figure(series: list[dict], loads: list[str]):
    """Held force (top) and isotropy (bottom) against time, one column per load (returned)."""
    plt = common.pyplot()
    fig, axes = plt.subplots(2, len(loads), figsize=(5.5 * len(loads), 7), squeeze=False)
    for j, load in enumerate(loads):
        for fs, colour in zip(F_STARS, ("tab:red", "tab:green", "tab:blue"), strict=True):
            rows = [r for r in series if r["load"] == load and abs(r["f_star"] - fs) < 1e-9]
            t = np.array([r["time"] for r in rows])
            for i, (key, label) in enumerate((("held", "held force / initial"), ("isotropy", "<d> along x / across"))):
                y = np.array([r[f"{key}_mean"] for r in rows])
                e = np.array([r[f"{key}_std"] for r in rows])
                ax = axes[i, j]
                ax.errorbar(t, y, e, fmt="o", ms=2.5, color=colour, elinewidth=0.6, label=f"F* = {fs:.2f} F0")
                if key == "held":
                    p, tau, *_ = fit(t, y)
                    if np.isfinite(tau):
                        ax.plot(t, decay(t, p, tau), color=colour, lw=1, label=f"tau = {tau:.1f} s, plateau {p:.2f}")
                ax.set_xlabel("t (s)")
                ax.set_ylabel(label)
        axes[0, j].set_title(f"load: {load}")
        axes[0, j].legend(fontsize=7)
        axes[1, j].axhline(1.0, color="k", lw=0.5)
    fig.tight_layout()
    return fig


def grid(quick: bool, n: int | None = None, seeds: int | None = None) -> list[dict]:
    """Sweep points: every load of the plan x F* x seed (quick: N = 100, 2 seeds, short runs)."""
    n = n or (100 if quick else 400)
    seeds = seeds or (2 if quick else 3)
    plan = QUICK_PLAN if quick else PLAN
    return [dict(n=n, seed=s, f_star=fs, load=load, until=until, interval=interval)
            for load, (until, interval) in plan.items() for fs in F_STARS for s in range(1, seeds + 1)]


def run(quick: bool = False, out: Path | None = None, *, scheduler=None, workers: int | None = None,
        quiet: bool = False, n: int | None = None, seeds: int | None = None) -> dict:
    """Run the study (:mod:`common` outputs).

    Parameters
    ----------
    quick : bool
        N = 100, 2 seeds, 10 s at ``fig2`` and 1 s at ``link_F0`` (seconds).
    out : Path, optional
        Output folder (default ``results/fig5_relaxation/``, quick ``results/quick/fig5_relaxation/``).
    scheduler, workers, quiet
        Sweep options (:func:`equitissue.sweep.run_sweep`).
    n, seeds : int, optional
        Sheet size and seeds per group (default 400 and 3; quick 100 and 2).

    Returns
    -------
    dict
        ``records``, ``rows`` (fits per load and F*), ``series``, and ``out``, ``png``,
        ``files``, ``wall_time``.
    """
    study = common.Study(NAME, quick, out)
    loads = list(QUICK_PLAN if quick else PLAN)
    records = study.sweep(task, grid(quick, n, seeds), scheduler=scheduler, workers=workers, quiet=quiet)
    rows, series = analyse(records, loads)
    study.table(series, "series")
    study.table(rows, "summary")
    study.figure(figure(series, loads), dpi=130)
    return study.result(records=records, rows=rows, series=series)


def main(argv: list[str] | None = None) -> dict:
    """Command line: the common options and ``--n``, ``--seeds``; prints the fits."""
    parser = common.parser(__doc__)
    parser.add_argument("--n", type=positive_int, default=None, help="particles (default 400, quick 100)")
    parser.add_argument("--seeds", type=positive_int, default=None, help="seeds per group (default 3, quick 2)")
    args = parser.parse_args(argv)
    res = run(**common.sweep_options(args), n=args.n, seeds=args.seeds)
    common.print_rows(res["rows"], 3)
    common.print_done(res)
    return res


if __name__ == "__main__":
    main()
