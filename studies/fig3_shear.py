"""Fig. 3: 2D shear modulus G2D against E2D / 2(1 + nu2D) (in-plane shear).

Paper section "In-plane shear": forces on the stripes y < 0.1 L (-x) and
y > 0.9 L (+x), loaded particles constrained to move along x, continuation
over F/F0 = 0.4, ..., 3.2; G2D = 1/c from the mean x-displacement of the
loaded stripes (the paper's measure). E2D and nu2D come from uniaxial tension
of the same sheet. Also reported: G2D_middle, the mean shear strain across
the middle of the sample (exact for an isotropic material whatever the
stress distribution), and an exactly isotropic control, the triangular
lattice (six-fold symmetry makes 2D linear elasticity isotropic), which shows
how much of any deviation from G = E/2(1+nu) the test geometry itself causes.

Run: ``python studies/fig3_shear.py [--quick] [--scheduler ADDR] [--workers N] [--out DIR]``
Writes ``results/fig3_shear/`` (``--quick``: ``results/quick/fig3_shear/``):
``runs.jsonl``, ``runs.csv``, ``summary.csv`` (by sheet, N and k1/k3) and
``fig3_shear.png`` (:mod:`common`); prints a table.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

import equitissue as et
from equitissue.analysis import shear_modulus, uniaxial_moduli

sys.path.insert(0, str(Path(__file__).resolve().parent))
import common  # noqa: E402

NAME = "fig3_shear"
VALUES = ("G2D", "G2D_middle", "E2D", "nu2D", "E2D_middle", "nu2D_middle", "iso", "iso_middle", "ratio",
          "ratio_middle", "max_shear")


def make_sheet(lattice: str, n: int, seed: int, k1: float, k2: float):
    if lattice == "random":
        return et.random_sheet(n, seed=seed, k1=k1, k2=k2, k3=1.0)
    nx = int(round(np.sqrt(n / 0.866)))  # rows are sqrt(3)/2 apart: a square of about n particles
    return et.triangular_sheet(nx, int(round(n / nx)), k1=k1, k2=k2, k3=1.0)


def task(n: int, seed: int, k1: float, k2: float = 0.01, lattice: str = "random") -> dict:
    """One sheet: G2D from shear, E2D and nu2D from uniaxial tension (k3 = 1)."""
    t0 = time.perf_counter()
    sheet = make_sheet(lattice, n, seed, k1, k2)
    g = shear_modulus(sheet)
    u = uniaxial_moduli(sheet)
    iso = u["E2D"] / (2 * (1 + u["nu2D"]))
    iso_mid = u["E2D_middle"] / (2 * (1 + u["nu2D_middle"]))
    return dict(G2D=g["G2D"], G2D_middle=g["G2D_middle"], r2=g["r2"], max_shear=g["max_shear"], E2D=u["E2D"],
                nu2D=u["nu2D"], E2D_middle=u["E2D_middle"], nu2D_middle=u["nu2D_middle"], iso=iso,
                iso_middle=iso_mid, ratio=g["G2D"] / iso, ratio_middle=g["G2D_middle"] / iso_mid,
                n_particles=sheet.n_particles, n_links=sheet.n_links, wall_time=time.perf_counter() - t0)


def grid(quick: bool) -> list[dict]:
    if quick:
        return ([dict(n=150, seed=s, k1=float(k)) for k in (1e-3, 1e-1, 1e1) for s in range(2)]
                + [dict(n=150, seed=0, k1=1e-3, lattice="triangular")])
    k1s = [float(k) for k in np.logspace(-3, 2, 16)]
    return ([dict(n=n, seed=s, k1=k) for n in (400, 1100) for k in k1s for s in range(10)]
            + [dict(n=460, seed=0, k1=k, lattice="triangular") for k in k1s])


def inset(ax, n: int = 400, k1: float = 0.01) -> None:
    from equitissue.analysis import continuation, load_steps
    from equitissue.io.plot import plot_tissue

    sheet = et.random_sheet(n, seed=0, k1=k1)
    forces = load_steps() * et.force_unit(sheet)
    eq = continuation(sheet, et.scenes.shear, forces)[-1]
    plot_tissue(eq.tissue, ax, et.scenes.shear(sheet, forces[-1]), linewidth=0.5)
    ax.set_title(f"k1/k3 = {k1}, F = 3.2 F0 (red compression,\ngreen tension, blue neutral)", fontsize=6)
    for f in (ax.set_xticks, ax.set_yticks):
        f([])
    ax.set_xlabel("")
    ax.set_ylabel("")


def figure(rows: list[dict]):
    """The figure (returned, not saved)."""
    plt = common.pyplot()

    fig, axes = plt.subplots(1, 2, figsize=(12, 5.2), layout="constrained")
    for ax, suffix, title in ((axes[0], "", "a  paper's measure: mean x of the loaded stripes"),
                              (axes[1], "_middle", "b  mean shear strain across the middle")):
        for (lattice, n), style in zip(sorted({(r["lattice"], r["n"]) for r in rows}), ("o", "s", "D", "^"),
                                       strict=False):
            sel = [r for r in rows if (r["lattice"], r["n"]) == (lattice, n)]
            x = [r[f"iso{suffix}_mean"] for r in sel]
            y = [r[f"G2D{suffix}_mean"] for r in sel]
            label = f"random sheet N = {n} ({sel[0]['count']} seeds)" if lattice == "random" else \
                f"triangular lattice N ~ {n} (isotropic control)"
            sc = ax.scatter(x, y, c=np.log10([r["k1"] for r in sel]), cmap="viridis", marker=style, s=22,
                            vmin=-3, vmax=2, label=label, edgecolors="k" if lattice == "random" else "r",
                            linewidths=0.3 if lattice == "random" else 1.0)
            ax.errorbar(x, y, xerr=[r[f"iso{suffix}_std"] for r in sel], yerr=[r[f"G2D{suffix}_std"] for r in sel],
                        fmt="none", ecolor="0.6", lw=0.6, zorder=0)
        lim = np.array([0.2, 1.5 * max(r[f"iso{suffix}_mean"] for r in rows)])
        ax.plot(lim, lim, color="tab:green", lw=1.2, label="G = E / 2(1 + nu)")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("E2D / 2(1 + nu2D)  (units of k3)")
        ax.set_ylabel("G2D  (2D shear modulus, units of k3)")
        ax.set_title(title, fontsize=9)
        ax.legend(fontsize=7, loc="lower right" if suffix == "" else "upper left")
    fig.colorbar(sc, ax=axes, label="log10 k1/k3", shrink=0.8, fraction=0.04)
    inset(axes[0].inset_axes([0.03, 0.55, 0.4, 0.42]))
    return fig


def table(rows: list[dict]) -> str:
    lines = [f"{'sheet':>10} {'N':>5} {'k1/k3':>8} {'G2D':>17} {'E/2(1+nu)':>10} {'ratio':>15} "
             f"{'G2D_mid':>8} {'ratio_mid':>15}"]
    for r in rows:
        lines.append(f"{r['lattice']:>10} {r['n']:>5} {r['k1']:>8.3g} {r['G2D_mean']:>8.4f} +- {r['G2D_std']:.4f}"
                     f" {r['iso_mean']:>10.4f} {r['ratio_mean']:>6.3f} +- {r['ratio_std']:.3f}"
                     f" {r['G2D_middle_mean']:>8.4f} {r['ratio_middle_mean']:>6.3f} +- {r['ratio_middle_std']:.3f}")
    return "\n".join(lines)


def run(quick: bool = False, out: Path | None = None, *, scheduler=None, workers: int | None = None,
        quiet: bool = False) -> dict:
    """Run the study (:mod:`common` outputs).

    Parameters
    ----------
    quick : bool
        A few N = 150 sheets and one lattice (seconds) instead of the full sweep.
    out : Path, optional
        Output folder (default ``results/fig3_shear/``, quick ``results/quick/fig3_shear/``).
    scheduler, workers, quiet
        Sweep options (:func:`equitissue.sweep.run_sweep`).

    Returns
    -------
    dict
        ``records``, ``rows`` (summary by lattice, N, k1/k3), and ``out``, ``png``, ``files``,
        ``wall_time``.
    """
    study = common.Study(NAME, quick, out)
    records = study.sweep(task, grid(quick), scheduler=scheduler, workers=workers, quiet=quiet)
    for r in records:
        r["params"].setdefault("lattice", "random")
    rows = study.summary(records, ("lattice", "n", "k1"), VALUES)
    study.figure(figure(rows))
    return study.result(records=records, rows=rows)


def main(argv: list[str] | None = None) -> dict:
    """Command line: ``--quick``, ``--out``, ``--scheduler``, ``--workers``; prints the table."""
    args = common.parser(__doc__).parse_args(argv)
    res = run(**common.sweep_options(args))
    print(table(res["rows"]))
    common.print_done(res)
    return res


if __name__ == "__main__":
    main()
