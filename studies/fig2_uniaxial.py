"""Fig. 2: 2D Young's modulus and Poisson's ratio against k1/k3 (uniaxial tension).

Paper section "Uniaxial tension": random sheets (the paper's initial
condition), outward forces on the stripes x < 0.1 L and x > 0.9 L (eqs
``uniax``, ``extforce``), continuation over F/F0 = 0.4, 0.8, ..., 3.2 and
linear fits E2D = 1/a, nu2D = b/a (see :mod:`equitissue.analysis` for how L
and W are measured). Also checks that k2 does not change the planar result,
also with the full 6N (3D) solve where the twist terms are present.

Run: ``python studies/fig2_uniaxial.py [--quick] [--scheduler ADDR] [--workers N] [--out DIR]``
Writes ``results/fig2_uniaxial/`` (``--quick``: ``results/quick/fig2_uniaxial/``):
``runs.jsonl``, ``runs.csv``, ``summary.csv`` (the main sweep by N and k1/k3),
``k2_check.csv`` and ``fig2_uniaxial.png`` (:mod:`common`); prints a table.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

import equitissue as et
from equitissue.analysis import uniaxial_moduli

sys.path.insert(0, str(Path(__file__).resolve().parent))
import common  # noqa: E402

NAME = "fig2_uniaxial"
VALUES = ("E2D", "nu2D", "E2D_middle", "nu2D_middle", "r2_L", "r2_W", "max_strain")


def task(n: int, seed: int, k1: float, k2: float = 0.01, planar: bool = True) -> dict:
    """One sheet: moduli from uniaxial tension over 0 < F/F0 <= 3.2 (k3 = 1)."""
    t0 = time.perf_counter()
    sheet = et.random_sheet(n, seed=seed, k1=k1, k2=k2, k3=1.0)
    out = uniaxial_moduli(sheet, planar=None if planar else False)
    keep = {k: out[k] for k in (*VALUES, "L0", "W0", "width", "iterations", "planar", "dofs")}
    return dict(keep, n_particles=sheet.n_particles, n_links=sheet.n_links, wall_time=time.perf_counter() - t0)


def grid(quick: bool) -> tuple[list[dict], list[dict]]:
    """Main sweep and k2 check parameters."""
    if quick:
        main = [dict(n=150, seed=s, k1=float(k)) for k in (1e-3, 1e-1, 1e1) for s in range(2)]
        check = [dict(n=150, seed=0, k1=1e-1, k2=k2, planar=p) for k2 in (1e-3, 1.0) for p in (True, False)]
        return main, check
    k1s = np.logspace(-3, 2, 16)
    main = [dict(n=n, seed=s, k1=float(k)) for n in (400, 1100) for k in k1s for s in range(10)]
    # 6N solves only where the planar state is a minimum in 3D: for k1/k3 <~ 1e-2 the stretched sheet's
    # compressed links make it a saddle (out-of-plane, wrinkling modes), see studies/RESULTS.md.
    check = [dict(n=400, seed=s, k1=k, k2=k2, planar=p) for k in (1e-1, 1.0, 1e1) for s in range(2)
             for k2 in (1e-3, 1.0) for p in (True, False)]
    return main, check


def k2_check(records: list[dict]) -> dict:
    """Largest difference of E2D, nu2D between k2 values and planar / 3D solves at equal (n, seed, k1)."""
    groups: dict[tuple, list[dict]] = {}
    for r in records:
        p = r["params"]
        groups.setdefault((p["n"], p["seed"], p["k1"]), []).append(r["result"])
    dE = max(max(x["E2D"] for x in g) - min(x["E2D"] for x in g) for g in groups.values())
    dnu = max(max(x["nu2D"] for x in g) - min(x["nu2D"] for x in g) for g in groups.values())
    solved_3d = sum(not r["result"]["planar"] for r in records)
    return dict(max_dE2D=dE, max_dnu2D=dnu, groups=len(groups), runs=len(records), solved_3d=solved_3d)


def inset(ax, n: int = 400, k1: float = 0.01) -> None:
    """A stretched sheet at F = 3.2 F0, links coloured by strain."""
    from equitissue.analysis import continuation, load_steps
    from equitissue.io.plot import plot_tissue

    sheet = et.random_sheet(n, seed=0, k1=k1)
    forces = load_steps() * et.force_unit(sheet)
    eq = continuation(sheet, et.scenes.uniaxial, forces)[-1]
    plot_tissue(eq.tissue, ax, et.scenes.uniaxial(sheet, forces[-1]), linewidth=0.5)
    ax.set_title(f"k1/k3 = {k1}, F = 3.2 F0\nred compression, green tension, blue neutral", fontsize=6)
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_xlabel("")
    ax.set_ylabel("")


def figure(rows: list[dict], check: dict):
    """Panels a (E2D) and b (nu2D) against k1/k3, with the stretched-sheet inset."""
    import matplotlib.ticker

    plt = common.pyplot()

    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4.5))
    for n, marker in zip(sorted({r["n"] for r in rows}), "os^", strict=False):
        sel = [r for r in rows if r["n"] == n]
        k = np.array([r["k1"] for r in sel])
        for ax, v in ((a, "E2D"), (b, "nu2D")):
            ax.errorbar(k, [r[f"{v}_mean"] for r in sel], yerr=[r[f"{v}_std"] for r in sel], fmt=marker + "-",
                        ms=4, capsize=2, label=f"N = {n} ({sel[0]['count']} seeds)")
    a.axhline(1.0, color="0.5", ls=":", lw=1, label="E2D = k3 (paper, k1 << k3)")
    b.axhline(1 / (2 * np.tan(np.pi / 3)), color="0.5", ls=":", lw=1, label="1/[2 tan(pi/3)] = 0.29 (paper)")
    b.axhline(0.0, color="k", lw=0.5)
    for ax in (a, b):
        ax.set_xscale("log")
        ax.set_xlabel("k1 / k3 (bend / stretch stiffness, in cell size^2)")
        ax.legend(fontsize=7, loc="lower left" if ax is b else "lower right")
    a.set_yscale("log")
    a.yaxis.set_major_formatter(matplotlib.ticker.ScalarFormatter())
    a.yaxis.set_minor_formatter(matplotlib.ticker.ScalarFormatter())
    a.set_ylabel("E2D / k3 (2D Young's modulus, dimensionless)")
    b.set_ylabel("nu2D (2D Poisson's ratio, dimensionless)")
    a.set_title("a  Young's modulus (mean +- std over seeds)")
    b.set_title(f"b  Poisson's ratio; k2 changes nothing: max |dE2D| = {check['max_dE2D']:.1e}", fontsize=9)
    inset(a.inset_axes([0.03, 0.4, 0.42, 0.5]))
    fig.tight_layout()
    return fig


def table(rows: list[dict]) -> str:
    lines = [f"{'N':>5} {'k1/k3':>9} {'seeds':>5} {'E2D/k3':>16} {'nu2D':>16} {'E2D_mid':>8} {'nu2D_mid':>8}"]
    for r in rows:
        lines.append(f"{r['n']:>5} {r['k1']:>9.3g} {r['count']:>5} {r['E2D_mean']:>8.4f} +- {r['E2D_std']:.4f}"
                     f" {r['nu2D_mean']:>8.4f} +- {r['nu2D_std']:.4f} {r['E2D_middle_mean']:>8.4f}"
                     f" {r['nu2D_middle_mean']:>8.4f}")
    return "\n".join(lines)


def run(quick: bool = False, out: Path | None = None, *, scheduler=None, workers: int | None = None,
        quiet: bool = False) -> dict:
    """Run the study (:mod:`common` outputs).

    Parameters
    ----------
    quick : bool
        A few N = 150 sheets (seconds) instead of the full sweep.
    out : Path, optional
        Output folder (default ``results/fig2_uniaxial/``, quick ``results/quick/fig2_uniaxial/``).
    scheduler, workers, quiet
        Sweep options (:func:`equitissue.sweep.run_sweep`).

    Returns
    -------
    dict
        ``records`` (main sweep), ``rows`` (summary by N, k1/k3), ``k2_check``, and
        ``out``, ``png``, ``files``, ``wall_time``.
    """
    study = common.Study(NAME, quick, out)
    main_params, check_params = grid(quick)
    records = study.sweep(task, main_params + check_params, scheduler=scheduler, workers=workers, quiet=quiet)
    main = records[: len(main_params)]
    rows = study.summary(main, ("n", "k1"), VALUES)
    check = k2_check(records[len(main_params):])
    study.table([check], "k2_check")
    study.figure(figure(rows, check))
    return study.result(records=main, rows=rows, k2_check=check)


def main(argv: list[str] | None = None) -> dict:
    """Command line: ``--quick``, ``--out``, ``--scheduler``, ``--workers``; prints the table."""
    args = common.parser(__doc__).parse_args(argv)
    res = run(**common.sweep_options(args))
    print(table(res["rows"]))
    c = res["k2_check"]
    print(f"k2 check ({c['runs']} runs, {c['solved_3d']} of them 6N solves with twist, k2 in {{1e-3, 1}}): "
          f"max |dE2D| = {c['max_dE2D']:.2e}, max |dnu2D| = {c['max_dnu2D']:.2e}")
    common.print_done(res)
    return res


if __name__ == "__main__":
    main()
