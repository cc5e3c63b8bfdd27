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
These are secant values over the paper's load range (shear strain up to 0.5 at
k1/k3 = 1e-3). Beside them, suffix ``_lin``: the tangent (zero-load) values
from the exact linear response, one solve with the stress-free stiffness
matrix per load case (:func:`equitissue.analysis.tangent_shear_modulus`,
:func:`equitissue.analysis.tangent_uniaxial_moduli`), with the same gauges
and with an affine gauge over the central band (``G2D_affine``).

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
from equitissue.analysis import shear_modulus, tangent_shear_modulus, tangent_uniaxial_moduli, uniaxial_moduli

sys.path.insert(0, str(Path(__file__).resolve().parent))
import common  # noqa: E402

NAME = "fig3_shear"
VALUES = ("G2D", "G2D_middle", "E2D", "nu2D", "E2D_middle", "nu2D_middle", "iso", "iso_middle", "ratio",
          "ratio_middle", "max_shear", "G2D_lin", "G2D_middle_lin", "G2D_affine", "iso_lin", "iso_middle_lin",
          "iso_affine", "ratio_lin", "ratio_middle_lin", "ratio_affine", "G2D_middle_secant_over_tangent")
#: Exact shear modulus of the triangular lattice with central springs (units of k3).
LATTICE_G2D = np.sqrt(3) / 4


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
    lin = tangent(sheet)
    return dict(G2D=g["G2D"], G2D_middle=g["G2D_middle"], r2=g["r2"], max_shear=g["max_shear"], E2D=u["E2D"],
                nu2D=u["nu2D"], E2D_middle=u["E2D_middle"], nu2D_middle=u["nu2D_middle"], iso=iso,
                iso_middle=iso_mid, ratio=g["G2D"] / iso, ratio_middle=g["G2D_middle"] / iso_mid,
                **lin, G2D_middle_secant_over_tangent=g["G2D_middle"] / lin["G2D_middle_lin"],
                n_particles=sheet.n_particles, n_links=sheet.n_links, wall_time=time.perf_counter() - t0)


def tangent(sheet) -> dict:
    """Tangent G2D per gauge, the isotropic estimates E2D / 2(1 + nu2D) from the tangent uniaxial moduli
    of the matching gauge (stripes, middle, affine) and their ratios."""
    g = tangent_shear_modulus(sheet)
    u = tangent_uniaxial_moduli(sheet)
    out = {}
    for suffix, gkey, ukey in (("_lin", "G2D", ""), ("_middle_lin", "G2D_middle", "_middle"),
                               ("_affine", "G2D_affine", "_affine")):
        iso = u[f"E2D{ukey}"] / (2 * (1 + u[f"nu2D{ukey}"]))
        out[f"G2D{suffix}"] = g[gkey]
        out[f"iso{suffix}"] = iso
        out[f"ratio{suffix}"] = g[gkey] / iso
    return out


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


def _panel(ax, rows: list[dict], suffix: str, filled: bool):
    """G2D against E2D / 2(1 + nu2D) for one gauge (``suffix``), one marker style per sheet kind and N."""
    sc = None
    for (lattice, n), style in zip(sorted({(r["lattice"], r["n"]) for r in rows}), ("o", "s", "D", "^"),
                                   strict=False):
        sel = [r for r in rows if (r["lattice"], r["n"]) == (lattice, n)]
        x = [r[f"iso{suffix}_mean"] for r in sel]
        y = [r[f"G2D{suffix}_mean"] for r in sel]
        kind = "secant" if filled else "tangent"
        label = f"random N = {n} ({sel[0]['count']} seeds), {kind}" if lattice == "random" else \
            f"triangular lattice N ~ {n}, {kind}"
        edge = "k" if lattice == "random" else "r"
        colours = np.log10([r["k1"] for r in sel])
        if filled:
            sc = ax.scatter(x, y, c=colours, cmap="viridis", marker=style, s=22, vmin=-3, vmax=2, label=label,
                            edgecolors=edge, linewidths=0.3 if lattice == "random" else 1.0)
        else:
            ax.scatter(x, y, facecolors="none", edgecolors=edge, marker=style, s=30, linewidths=0.8, label=label)
        ax.errorbar(x, y, xerr=[r[f"iso{suffix}_std"] for r in sel], yerr=[r[f"G2D{suffix}_std"] for r in sel],
                    fmt="none", ecolor="0.6", lw=0.6, zorder=0)
    return sc


def figure(rows: list[dict]):
    """The figure (returned, not saved): per gauge, secant (filled, colour k1/k3) and tangent (open)."""
    plt = common.pyplot()

    fig, axes = plt.subplots(1, 3, figsize=(16, 5.4), layout="constrained")
    panels = ((axes[0], ("", "_lin"), "a  paper's measure (loaded stripes): secant and tangent"),
              (axes[1], ("_middle", "_middle_lin"), "b  mean shear strain across the middle: secant and tangent"),
              (axes[2], ("_affine",), "c  tangent, affine gauge over the central band"))
    sc = None
    for ax, suffixes, title in panels:
        for suffix in suffixes:
            sc = _panel(ax, rows, suffix, filled=not (suffix.endswith("_lin") or suffix == "_affine")) or sc
        top = max(r[f"iso{sfx}_mean"] for r in rows for sfx in suffixes)
        lim = np.array([0.2, 1.5 * top])
        ax.plot(lim, lim, color="tab:green", lw=1.2, label="G = E / 2(1 + nu)")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("E2D / 2(1 + nu2D), same gauge  (units of k3)")
        ax.set_ylabel("G2D  (2D shear modulus, units of k3)")
        ax.set_title(title, fontsize=9)
        ax.legend(fontsize=6, loc="lower right" if ax is axes[0] else "upper left")
    fig.colorbar(sc, ax=axes, label="log10 k1/k3 (filled markers)", shrink=0.8, fraction=0.03)
    inset(axes[0].inset_axes([0.03, 0.55, 0.4, 0.42]))
    return fig


def table(rows: list[dict]) -> str:
    lines = [f"{'sheet':>10} {'N':>5} {'k1/k3':>8} {'G2D':>17} {'E/2(1+nu)':>10} {'ratio':>15} "
             f"{'G2D_mid':>8} {'ratio_mid':>15} {'G_lin':>7} {'r_lin':>6} {'Gmid_lin':>8} {'rmid_lin':>8}"
             f" {'G_aff':>7} {'r_aff':>6}"]
    for r in rows:
        lines.append(f"{r['lattice']:>10} {r['n']:>5} {r['k1']:>8.3g} {r['G2D_mean']:>8.4f} +- {r['G2D_std']:.4f}"
                     f" {r['iso_mean']:>10.4f} {r['ratio_mean']:>6.3f} +- {r['ratio_std']:.3f}"
                     f" {r['G2D_middle_mean']:>8.4f} {r['ratio_middle_mean']:>6.3f} +- {r['ratio_middle_std']:.3f}"
                     f" {r['G2D_lin_mean']:>7.4f} {r['ratio_lin_mean']:>6.3f} {r['G2D_middle_lin_mean']:>8.4f}"
                     f" {r['ratio_middle_lin_mean']:>8.3f} {r['G2D_affine_mean']:>7.4f} {r['ratio_affine_mean']:>6.3f}")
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
