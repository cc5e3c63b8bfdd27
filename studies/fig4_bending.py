"""Fig. 4: effective bending modulus EI against k1 for k2 = 1e-3 ... 1e1, and thickness w.

Paper section "Bending": a random sheet in 3D, the left 10% clamped, a +z
force on the rightmost 10% (``scenes.plate_bending``), small deflections
(tip deflection 1% of the lever arm, three load steps to check that z is
linear in F); EI from eq ``flex`` z = F L^3 / (3 EI), the deflection
profile checked against a cubic, and the effective thickness
w = sqrt(12 EI / (E2D W)) (the paper's w = 2 L sqrt(F / (E2D z)) with L the
lever arm and width), E2D from uniaxial tension of the same sheet (the
secant value over 0 < F/F0 <= 3.2, as in Fig. 2). Also w_paper: the paper's
formula with L the side length of the sample. Tangent values: ``EI_linear``
(exact linear response of the clamped sheet) and ``w_linear``, from
``EI_linear`` and the tangent E2D of the same gauge
(:func:`equitissue.analysis.tangent_uniaxial_moduli`); ``w_affine`` with the
affine-gauge E2D.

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
from equitissue.analysis import bending_modulus, effective_thickness, tangent_uniaxial_moduli, uniaxial_moduli

sys.path.insert(0, str(Path(__file__).resolve().parent))
import common  # noqa: E402

NAME = "fig4_bending"
VALUES = ("EI", "EI_linear", "w", "w_linear", "w_affine", "w_paper", "E2D", "E2D_lin", "E2D_affine", "nonlinearity",
          "r2_cubic", "r2_quadratic", "r2_clamped", "load_point_ratio")
K2S = (1e-3, 1e-2, 1e-1, 1.0, 1e1)


def task(n: int, seed: int, k1: float, k2: float) -> dict:
    """One sheet: EI from plate bending, E2D from uniaxial tension, thickness w (k3 = 1)."""
    t0 = time.perf_counter()
    sheet = et.random_sheet(n, seed=seed, k1=k1, k2=k2, k3=1.0)
    b = bending_modulus(sheet)
    E2D = uniaxial_moduli(sheet)["E2D"]
    lin = tangent_uniaxial_moduli(sheet)
    w = effective_thickness(b["EI"], E2D, b["width"])
    w_paper = 2 * b["length"] * np.sqrt(3 * b["EI"] / (b["lever"] ** 3 * E2D))  # z/F = lever^3 / (3 EI)
    keep = {k: b[k] for k in ("EI", "EI_linear", "nonlinearity", "r2", "r2_cubic", "r2_quadratic", "r2_clamped",
                              "lever", "width", "length", "max_deflection", "iterations")}
    return dict(keep, E2D=E2D, w=w, w_paper=float(w_paper), E2D_lin=lin["E2D"], E2D_affine=lin["E2D_affine"],
                w_linear=effective_thickness(b["EI_linear"], lin["E2D"], b["width"]),
                w_affine=effective_thickness(b["EI_linear"], lin["E2D_affine"], b["width"]),
                load_point_ratio=b["load_point"] / b["lever"],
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


def side_view(ax, n: int = 400, k1: float = 0.01, k2: float = 0.01) -> None:
    """Panel c: side view (x, z) of a bent sheet at a tip deflection of 1% of the lever arm, with the
    clamped Euler-Bernoulli cantilever fit z = A s^2 + B s^3 over the unloaded span."""
    from equitissue.analysis import continuation, linear_response

    sheet = et.random_sheet(n, seed=0, k1=k1, k2=k2)
    low, high = et.scenes.stripes(sheet)
    x = sheet.positions[:, 0]
    edge = float(x[low].max())
    dr, _ = linear_response(sheet, et.scenes.plate_bending(sheet, 1.0))
    force = 0.01 * (float(x[high].mean()) - edge) / float(dr[high, 2].mean())  # tip at 1% of the lever arm
    eq = continuation(sheet, et.scenes.plate_bending, [force], tol=1e-13)[-1].tissue
    z = eq.positions[:, 2]
    span = (x > edge) & (x < x[high].min())
    s = x[span] - edge
    (A, B), *_ = np.linalg.lstsq(np.column_stack([s**2, s**3]), z[span], rcond=None)
    ss = np.linspace(0, s.max(), 100)
    ax.axvspan(x.min(), edge, color="0.85", label="clamped 10%")
    ax.plot(x, z, ".", ms=2.5, color="tab:blue", label="particles (all y)")
    ax.plot(x[high], z[high], ".", ms=3, color="tab:red", label=f"loaded 10% (F = {force:.2g} F0, +z)")
    ax.plot(edge + ss, A * ss**2 + B * ss**3, "k-", lw=1, label="cantilever fit z = A s^2 + B s^3")
    ax.set_xlabel("x (cell sizes)")
    ax.set_ylabel("z deflection (cell sizes; 1% of the lever arm at the tip)")
    ax.set_title(f"c  side view, N = {n}, k1 = k2 = {k1} k3 (z axis stretched)", fontsize=9)
    ax.legend(fontsize=7, loc="upper left")


def figure(rows: list[dict], side_n: int = 400):
    """The figure (returned, not saved); panel c shows a sheet of ``side_n`` particles."""
    plt = common.pyplot()

    fig, (a, b, c) = plt.subplots(1, 3, figsize=(16, 4.8))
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
        b.plot(k, [r["w_linear_mean"] for r in sel], "--", color=colour, lw=0.8)
    b.plot([], [], "k--", lw=0.8, label="tangent E2D (F -> 0)")
    others = [r for r in rows if r["n"] != n_main]
    for r, marker in zip(others, "*PXdv^<>", strict=False):
        b.errorbar([r["k1"]], [r["w_mean"]], yerr=[r["w_std"]], fmt=marker, color="k", ms=7,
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
    b.set_title("b  thickness of the plate with the same EI and E2D (solid: secant E2D)", fontsize=9)
    side_view(c, n=side_n)
    fig.tight_layout()
    return fig


def table(rows: list[dict]) -> str:
    lines = [f"{'N':>5} {'k1/k3':>8} {'k2/k3':>7} {'EI/k3':>18} {'w':>16} {'w_lin':>7} {'w_paper':>7} {'E2D':>6} "
             f"{'E2D_lin':>7} {'nonlin':>8} {'r2cub':>7} {'r2quad':>7} {'r2EB':>7}"]
    for r in rows:
        lines.append(f"{r['n']:>5} {r['k1']:>8.3g} {r['k2']:>7.3g} {r['EI_mean']:>9.4g} +- {r['EI_std']:<6.2g}"
                     f" {r['w_mean']:>7.4f} +- {r['w_std']:.4f} {r['w_linear_mean']:>7.4f} {r['w_paper_mean']:>7.4f}"
                     f" {r['E2D_mean']:>6.3f} {r['E2D_lin_mean']:>7.3f}"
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
    study.figure(figure(rows, side_n=150 if quick else 400))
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
