"""Fig. 4: effective bending modulus EI against k1 for k2 = 1e-3 ... 1e1, and thickness w.

Paper section "Bending": a random sheet in 3D, the left 10% clamped, a +z
force on the rightmost 10% (``scenes.plate_bending``), small deflections
(tip deflection 1% of the lever arm, three load steps to check that z is
linear in F); EI from eq ``flex`` z = F L^3 / (3 EI), the deflection
profile checked against a cubic, and the effective thickness
w = sqrt(12 EI / (E2D W)) (the paper's w = 2 L sqrt(F / (E2D z)) with L the
lever arm and width), E2D from uniaxial tension of the same sheet. Also
w_paper: the paper's formula with L the side length of the sample.

Run: ``python studies/fig4_bending.py [--quick] [--scheduler ADDR] [--workers N] [--out DIR]``
Writes ``results/fig4_bending/`` (``--quick``: ``results/quick/fig4_bending/``):
``runs.jsonl``, ``runs.csv``, ``summary.csv`` (by N, k1/k3 and k2/k3), ``exponents.csv`` and
``fig4_bending.png`` (:mod:`common`); prints a table.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

import equitissue as et
from equitissue.analysis import bending_modulus, effective_thickness, uniaxial_moduli

sys.path.insert(0, str(Path(__file__).resolve().parent))
import common  # noqa: E402

NAME = "fig4_bending"
VALUES = ("EI", "EI_linear", "w", "w_paper", "E2D", "nonlinearity", "r2_cubic", "r2_quadratic", "r2_clamped",
          "load_point_ratio")
K2S = (1e-3, 1e-2, 1e-1, 1.0, 1e1)


def task(n: int, seed: int, k1: float, k2: float) -> dict:
    """One sheet: EI from plate bending, E2D from uniaxial tension, thickness w (k3 = 1)."""
    t0 = time.perf_counter()
    sheet = et.random_sheet(n, seed=seed, k1=k1, k2=k2, k3=1.0)
    b = bending_modulus(sheet)
    E2D = uniaxial_moduli(sheet)["E2D"]
    w = effective_thickness(b["EI"], E2D, b["width"])
    w_paper = 2 * b["length"] * np.sqrt(3 * b["EI"] / (b["lever"] ** 3 * E2D))  # z/F = lever^3 / (3 EI)
    keep = {k: b[k] for k in ("EI", "EI_linear", "nonlinearity", "r2", "r2_cubic", "r2_quadratic", "r2_clamped",
                              "lever", "width", "length", "max_deflection", "iterations")}
    return dict(keep, E2D=E2D, w=w, w_paper=float(w_paper), load_point_ratio=b["load_point"] / b["lever"],
                n_particles=sheet.n_particles, n_links=sheet.n_links, wall_time=time.perf_counter() - t0)


def grid(quick: bool) -> list[dict]:
    if quick:
        return [dict(n=150, seed=0, k1=float(k1), k2=k2) for k1 in (1e-3, 1e-2, 1e-1) for k2 in (1e-3, 1e-2, 1e1)]
    k1s = [float(k) for k in np.logspace(-3, 1, 13)]
    return ([dict(n=400, seed=s, k1=k1, k2=k2) for k2 in K2S for k1 in k1s for s in range(5)]
            + [dict(n=1100, seed=s, k1=0.01, k2=k2) for k2 in (0.01, 1.0, 10.0) for s in range(5)])


#: Regimes of k1/k2 for the local exponents d log EI / d log k1 (paper: EI ~ k1 when k2 >> k1,
#: weakly dependent on k1 when k2 < k1).
REGIMES = {"k2 >> k1 (k1/k2 <= 1e-3)": (0.0, 1e-3), "k2 > k1 (1e-2 <= k1/k2 <= 1)": (1e-2, 1.0),
           "k2 << k1 (k1/k2 >= 10)": (10.0, np.inf)}


def exponents(records: list[dict], n: int = 400) -> dict:
    """Local exponents d log EI / d log k1 between neighbouring k1 at fixed k2, grouped by the
    regime of k1/k2 at the pair's geometric mean: mean over pairs per seed, then mean +- std over seeds.

    Returns ``{regime: (mean, std, seeds)}``.
    """
    per_seed: dict[str, list[float]] = {name: [] for name in REGIMES}
    for seed in sorted({r["params"]["seed"] for r in records}):
        slopes: dict[str, list[float]] = {name: [] for name in REGIMES}
        for k2 in sorted({r["params"]["k2"] for r in records}):
            sel = sorted((r["params"]["k1"], r["result"]["EI"]) for r in records if r["params"]["n"] == n
                         and r["params"]["k2"] == k2 and r["params"]["seed"] == seed)
            for (ka, ea), (kb, eb) in zip(sel, sel[1:], strict=False):
                ratio = np.sqrt(ka * kb) / k2
                for name, (lo, hi) in REGIMES.items():
                    if lo <= ratio <= hi:
                        slopes[name].append(np.log(eb / ea) / np.log(kb / ka))
        for name, s in slopes.items():
            if s:
                per_seed[name].append(float(np.mean(s)))
    return {name: (float(np.mean(v)), float(np.std(v, ddof=1)) if len(v) > 1 else 0.0, len(v))
            for name, v in per_seed.items() if v}


def inset(ax, n: int = 400, k1: float = 0.01, k2: float = 0.01) -> None:
    """Side view (x, z) of a bent sheet, links coloured by strain; z exaggerated."""
    from matplotlib.collections import LineCollection

    from equitissue.analysis import continuation
    from equitissue.io.plot import link_colors

    sheet = et.random_sheet(n, seed=0, k1=k1, k2=k2)
    eq = continuation(sheet, et.scenes.plate_bending, [3e-4], tol=1e-13)[-1].tissue
    seg = eq.positions[eq.links][:, :, [0, 2]]
    strain = eq.link_lengths() / eq.rest_length - 1.0
    ax.add_collection(LineCollection(seg, colors=link_colors(strain), linewidths=0.4))
    low, high = et.scenes.stripes(sheet)
    ax.plot(eq.positions[low, 0], eq.positions[low, 2], "s", ms=1.5, color="k")
    ax.quiver(eq.positions[high, 0], eq.positions[high, 2], 0, 1, color="k", scale=25, width=0.004)
    ax.autoscale_view()
    ax.set_title(f"side view, k1 = k2 = {k1} k3 (z exaggerated; squares clamped)", fontsize=6)
    ax.tick_params(labelsize=5)
    ax.set_xlabel("x (cell sizes)", fontsize=5, labelpad=1)
    ax.set_ylabel("z (cell sizes)", fontsize=5, labelpad=1)


def figure(rows: list[dict]):
    """The figure (returned, not saved)."""
    plt = common.pyplot()

    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4.6))
    k2s = sorted({r["k2"] for r in rows})
    red, green = np.array([0.85, 0.1, 0.05]), np.array([0.05, 0.55, 0.1])
    colours = [tuple((1 - x) * red + x * green) for x in np.linspace(0.0, 1.0, len(k2s))]
    n_main = min(r["n"] for r in rows)
    for k2, colour in zip(k2s, colours, strict=True):
        sel = [r for r in rows if r["k2"] == k2 and r["n"] == n_main]
        k = [r["k1"] for r in sel]
        a.errorbar(k, [r["EI_mean"] for r in sel], yerr=[r["EI_std"] for r in sel], color=colour, fmt="o-", ms=3,
                   capsize=2, label=f"k2/k3 = {k2:g}")
        b.errorbar(k, [r["w_mean"] for r in sel], yerr=[r["w_std"] for r in sel], color=colour, fmt="o-", ms=3,
                   capsize=2, label=f"k2/k3 = {k2:g}")
    for r in rows:
        if r["n"] != n_main:
            b.errorbar([r["k1"]], [r["w_mean"]], yerr=[r["w_std"]], fmt="k*", ms=8,
                       label=f"N = {r['n']}, k1 = {r['k1']:g}, k2 = {r['k2']:g}")
    b.axhline(3.0, color="0.4", ls="--", lw=1, label="w = 3 cell sizes (columnar 1:3, paper)")
    b.axhline(1 / 3, color="0.4", ls=":", lw=1, label="w = 1/3 cell size (squamous 3:1)")
    kk = np.array([1e-3, 1e1])
    a.plot(kk, 30 * kk, color="0.5", ls=":", lw=1, label="EI ~ k1")
    for ax in (a, b):
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("k1 / k3 (bend stiffness, in cell size^2)")
        ax.legend(fontsize=6, loc="upper left" if ax is a else "lower right")
    a.set_ylabel("EI / k3  (effective bending modulus, cell size^3)")
    b.set_ylabel("w  (effective thickness, cell sizes)")
    a.set_title(f"a  bending modulus, N = {n_main}, mean +- std over seeds", fontsize=9)
    b.set_title("b  thickness of the plate with the same EI and E2D", fontsize=9)
    inset(a.inset_axes([0.62, 0.07, 0.36, 0.26]))
    fig.tight_layout()
    return fig


def table(rows: list[dict]) -> str:
    lines = [f"{'N':>5} {'k1/k3':>8} {'k2/k3':>7} {'EI/k3':>18} {'w':>16} {'w_paper':>7} {'E2D':>6} "
             f"{'nonlin':>8} {'r2cub':>7} {'r2quad':>7} {'r2EB':>7}"]
    for r in rows:
        lines.append(f"{r['n']:>5} {r['k1']:>8.3g} {r['k2']:>7.3g} {r['EI_mean']:>9.4g} +- {r['EI_std']:<6.2g}"
                     f" {r['w_mean']:>7.4f} +- {r['w_std']:.4f} {r['w_paper_mean']:>7.4f} {r['E2D_mean']:>6.3f}"
                     f" {r['nonlinearity_mean']:>8.1e} {r['r2_cubic_mean']:>7.5f} {r['r2_quadratic_mean']:>7.5f}"
                     f" {r['r2_clamped_mean']:>7.4f}")
    return "\n".join(lines)


def run(quick: bool = False, out: Path | None = None, *, scheduler=None, workers: int | None = None,
        quiet: bool = False) -> dict:
    """Run the study (:mod:`common` outputs).

    Parameters
    ----------
    quick : bool
        Nine N = 150 sheets (seconds) instead of the full sweep.
    out : Path, optional
        Output folder (default ``results/fig4_bending/``, quick ``results/quick/fig4_bending/``).
    scheduler, workers, quiet
        Sweep options (:func:`equitissue.sweep.run_sweep`).

    Returns
    -------
    dict
        ``records``, ``rows`` (summary by N, k1/k3, k2/k3), ``exponents`` (``{regime: (mean,
        std, seeds)}`` of d log EI / d log k1), and ``out``, ``png``, ``files``, ``wall_time``.
    """
    study = common.Study(NAME, quick, out)
    records = study.sweep(task, grid(quick), scheduler=scheduler, workers=workers, quiet=quiet)
    rows = study.summary(records, ("n", "k1", "k2"), VALUES)
    slopes = exponents(records, min(r["n"] for r in rows))
    study.table([dict(regime=k, mean=m, std=s, seeds=c) for k, (m, s, c) in slopes.items()], "exponents")
    study.figure(figure(rows))
    return study.result(records=records, rows=rows, exponents=slopes)


def main(argv: list[str] | None = None) -> dict:
    """Command line: ``--quick``, ``--out``, ``--scheduler``, ``--workers``; prints the table."""
    args = common.parser(__doc__).parse_args(argv)
    res = run(**common.sweep_options(args))
    print(table(res["rows"]))
    for name, (m, s, cnt) in res["exponents"].items():
        print(f"d log EI / d log k1 ({name}): {m:.3f} +- {s:.3f} over {cnt} seeds")
    common.print_done(res)
    return res


if __name__ == "__main__":
    main()
