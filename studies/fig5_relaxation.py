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

Two loads:

* ``link_F0``: the paper's sentence "external forces that pulled
  longitudinal links with an average force of F0": the total force per side
  is calibrated so that the mean axial force ``k3 (d - ell)`` of links within
  30 degrees of x, between the stripes, is ``F0`` (a strain of ~175%).
* ``fig2``: ``F = 3.2 F0`` per side, the largest load of the paper's elastic
  study (Fig. 2), whose stretched configuration Fig. 5 starts from.
* ``link_F0/3``: calibrated to a mean longitudinal link force ``F0/3``
  (the paper's ``F*``), between the two.

    .venv/bin/python studies/fig5_relaxation.py [--quick] [--workers 2]

Writes results/fig5_relaxation/{runs.jsonl, series.csv, fits.csv, fig5.png}.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
from scipy.optimize import brentq, curve_fit

import equitissue as et
from equitissue.plasticity import Plasticity, PlasticityError, PlasticityParams, pinned_blas_threads
from equitissue.plasticity.observers import Observers
from equitissue.sweep import run_sweep, to_csv

OUT = Path(__file__).resolve().parent.parent / "results" / "fig5_relaxation"
F_STARS = (0.2, 1.0 / 3.0, 0.5)  # F*/F0; the paper's plastic studies use 1/3
#: Calibrated loads: mean longitudinal link force / F0.
LINK_TARGETS = {"link_F0": 1.0, "link_F0/3": 1.0 / 3.0}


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
    """Elastic equilibrium under the uniaxial load ``force`` per side (eq ``uniax``),
    reached by a continuation in steps of at most 2.5 F0."""
    F0 = et.force_unit(sheet)
    ws, cur = et.Workspace(), sheet
    for f in np.linspace(0, force, int(np.ceil(force / (2.5 * F0))) + 1)[1:]:
        cur = et.equilibrate(cur, et.scenes.uniaxial(sheet, force=f), workspace=ws, raise_on_failure=True).tissue
    return cur


def calibrated_force(sheet: et.Tissue, target: float = 1.0) -> float:
    """Load per side (in units of F0) giving a mean longitudinal link force ``target * F0``."""
    F0 = et.force_unit(sheet)
    return brentq(lambda f: longitudinal_force(stretch(sheet, f * F0), sheet) - target * F0, 5.0, 120.0,
                  xtol=0.05)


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
        F = calibrated_force(sheet, LINK_TARGETS[load]) if load in LINK_TARGETS else 3.2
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


def analyse(records: list[dict], loads: list[str]) -> list[dict]:
    rows, series = [], []
    for load in loads:
        for fs in F_STARS:
            every = [r["result"] for r in records if r["params"]["load"] == load and r["params"]["f_star"] == fs]
            runs = [r for r in every if r["status"] == "ok"] or every  # runs stopped by a failed solve left out
            m = min(len(r["held"]) for r in runs)
            t = np.asarray(runs[0]["time"][:m])
            H = np.array([r["held"][:m] for r in runs], float)
            I = np.array([r["isotropy"][:m] for r in runs], float)
            fits = np.array([fit(t, h) for h in H])
            p, tau, dp, dtau = fit(t, H.mean(0))
            mean = lambda key, runs=runs: float(np.mean([r[key] for r in runs]))  # noqa: E731
            rows.append(dict(
                load=load, f_star=fs, runs=len(runs), runs_started=len(every), load_per_side=mean("load_per_side"),
                longitudinal_force=mean("mean_longitudinal_force"), strain0=mean("strain0"),
                tau_mean_fit=tau, tau_mean_fit_err=dtau, plateau_mean_fit=p, plateau_mean_fit_err=dp,
                tau_runs_mean=float(np.nanmean(fits[:, 1])), tau_runs_std=float(np.nanstd(fits[:, 1], ddof=1)),
                plateau_runs_mean=float(np.nanmean(fits[:, 0])),
                plateau_runs_std=float(np.nanstd(fits[:, 0], ddof=1)),
                isotropy_start=float(I[:, 0].mean()), isotropy_end=float(I[:, -5:].mean()),
                isotropy_end_std=float(I[:, -5:].mean(1).std(ddof=1)), events_mean=mean("events"),
                wall_mean_s=mean("wall"), stopped=sum(r["status"] != "ok" for r in every)))
            for k, tk in enumerate(t):
                series.append(dict(load=load, f_star=fs, time=float(tk), held_mean=float(H[:, k].mean()),
                                   held_std=float(H[:, k].std(ddof=1)), isotropy_mean=float(I[:, k].mean()),
                                   isotropy_std=float(I[:, k].std(ddof=1))))
    to_csv(series, OUT / "series.csv")
    to_csv(rows, OUT / "fits.csv")
    return rows


def plot(loads: list[str]) -> None:
    import csv

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with open(OUT / "series.csv") as fh:
        data = list(csv.DictReader(fh))
    fig, axes = plt.subplots(2, len(loads), figsize=(5.5 * len(loads), 7), squeeze=False)
    for j, load in enumerate(loads):
        for fs, colour in zip(F_STARS, ("tab:red", "tab:green", "tab:blue"), strict=True):
            rows = [r for r in data if r["load"] == load and abs(float(r["f_star"]) - fs) < 1e-9]
            t = np.array([float(r["time"]) for r in rows])
            for i, (key, label) in enumerate((("held", "held force / initial"), ("isotropy", "<d> along x / across"))):
                y = np.array([float(r[f"{key}_mean"]) for r in rows])
                e = np.array([float(r[f"{key}_std"]) for r in rows])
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
    fig.savefig(OUT / "fig5.png", dpi=130)


def main() -> None:
    ap = argparse.ArgumentParser(description="Fig. 5: stress relaxation")
    ap.add_argument("--quick", action="store_true", help="small sample, short runs (smoke test)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--n", type=int, default=400)
    ap.add_argument("--seeds", type=int, default=3)
    args = ap.parse_args()
    n, seeds = (100, 2) if args.quick else (args.n, args.seeds)
    plan = {"fig2": 150.0, "link_F0/3": 60.0, "link_F0": 20.0}
    if args.quick:
        plan = {"fig2": 20.0, "link_F0": 5.0}
    interval = {"fig2": 1.0, "link_F0/3": 0.5}
    params = [dict(n=n, seed=s, f_star=fs, load=load, until=until, interval=interval.get(load, 0.25))
              for load, until in plan.items() for fs in F_STARS for s in range(1, seeds + 1)]
    OUT.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    records = run_sweep(task, params, OUT / ("runs_quick.jsonl" if args.quick else "runs.jsonl"),
                        workers=args.workers)
    rows = analyse(records, list(plan))
    plot(list(plan))
    for r in rows:
        print({k: (round(v, 3) if isinstance(v, float) else v) for k, v in r.items()})
    print(f"wall {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
