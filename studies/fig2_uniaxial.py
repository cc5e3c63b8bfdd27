"""Fig. 2: 2D Young's modulus and Poisson's ratio against k1/k3 (uniaxial tension).

Paper section "Uniaxial tension": random sheets (the paper's initial
condition), outward forces on the stripes x < 0.1 L and x > 0.9 L (eqs
``uniax``, ``extforce``), continuation over F/F0 = 0.4, 0.8, ..., 3.2 and
linear fits E2D = 1/a, nu2D = b/a (see :mod:`equitissue.analysis` for how L
and W are measured): secant values over the paper's load range, which is not
small strain (axial strain up to 0.15 at N = 400, k1/k3 = 1e-3). Beside them
the tangent (zero-load) moduli from the exact linear response, one solve with
the stress-free stiffness matrix per sheet
(:func:`equitissue.analysis.tangent_uniaxial_moduli`), read with the same
gauges and with an affine gauge over the central band (suffix ``_lin``,
``_affine``). Controls: the triangular lattice (exact E2D = 2 k3/sqrt(3),
nu2D = 1/3), which measures each gauge's bias, and tangent-only sheets of
N = 3000, which show how the linear values depend on the size. Also checks
that k2 does not change the planar result, also with the full 6N (3D) solve
where the twist terms are present.

Run: ``python studies/fig2_uniaxial.py [--quick] [--scheduler ADDR] [--workers N] [--out DIR]``
Writes ``results/fig2_uniaxial/`` (``--quick``: ``results/quick/fig2_uniaxial/``):
``runs.jsonl``, ``runs.csv``, ``summary.csv`` (the main sweep by N and k1/k3),
``k2_check.csv``, ``lattice.csv`` (gauge bias), ``size.csv`` (tangent moduli by N) and
``fig2_uniaxial.png`` (:mod:`common`); prints a table.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

import equitissue as et
from equitissue.analysis import tangent_uniaxial_moduli, uniaxial_moduli

sys.path.insert(0, str(Path(__file__).resolve().parent))
import common  # noqa: E402

NAME = "fig2_uniaxial"
SECANT = ("E2D", "nu2D", "E2D_middle", "nu2D_middle")
TANGENT = ("E2D_lin", "nu2D_lin", "E2D_middle_lin", "nu2D_middle_lin", "E2D_affine", "nu2D_affine")
VALUES = (*SECANT, *TANGENT, "r2_L", "r2_W", "max_strain", "secant_over_tangent")
#: Exact moduli of the triangular lattice with central springs (units of k3).
LATTICE_E2D, LATTICE_NU2D = 2 / np.sqrt(3), 1 / 3


def tangent(sheet) -> dict:
    """Tangent moduli of a stress-free sheet with the ``_lin`` / ``_affine`` names of this study."""
    t = tangent_uniaxial_moduli(sheet)
    return dict(E2D_lin=t["E2D"], nu2D_lin=t["nu2D"], E2D_middle_lin=t["E2D_middle"],
                nu2D_middle_lin=t["nu2D_middle"], E2D_affine=t["E2D_affine"], nu2D_affine=t["nu2D_affine"])


def make_sheet(lattice: str, n: int, seed: int, k1: float, k2: float):
    """A random sheet, or a triangular lattice of about ``n`` particles in a square."""
    if lattice == "random":
        return et.random_sheet(n, seed=seed, k1=k1, k2=k2, k3=1.0)
    nx = int(round(np.sqrt(n / 0.866)))  # rows are sqrt(3)/2 apart
    return et.triangular_sheet(nx, int(round(n / nx)), k1=k1, k2=k2, k3=1.0)


def task(n: int, seed: int, k1: float, k2: float = 0.01, planar: bool = True, lattice: str = "random",
         secant: bool = True) -> dict:
    """One sheet: secant moduli over 0 < F/F0 <= 3.2 and tangent moduli (k3 = 1); ``secant=False``:
    tangent only."""
    t0 = time.perf_counter()
    sheet = make_sheet(lattice, n, seed, k1, k2)
    out = tangent(sheet)
    if secant:
        sec = uniaxial_moduli(sheet, planar=None if planar else False)
        out.update({k: sec[k] for k in (*SECANT, "r2_L", "r2_W", "max_strain", "L0", "W0", "width", "iterations",
                                        "planar", "dofs")})
        out["secant_over_tangent"] = sec["E2D"] / out["E2D_lin"]
    rows = sheet.positions[:, 1]
    return dict(out, n_particles=sheet.n_particles, n_links=sheet.n_links, n_rows=len(np.unique(rows.round(6))),
                wall_time=time.perf_counter() - t0)


def grid(quick: bool) -> dict[str, list[dict]]:
    """Parameters of the main sweep, the k2 check, the lattice control and the size series."""
    if quick:
        return dict(main=[dict(n=150, seed=s, k1=float(k)) for k in (1e-3, 1e-1, 1e1) for s in range(2)],
                    check=[dict(n=150, seed=0, k1=1e-1, k2=k2, planar=p) for k2 in (1e-3, 1.0)
                           for p in (True, False)],
                    lattice=[dict(n=150, seed=0, k1=1e-3, lattice="triangular")],
                    size=[dict(n=n, seed=s, k1=1e-3, secant=False) for n in (150, 600) for s in range(2)])
    k1s = np.logspace(-3, 2, 16)
    main = [dict(n=n, seed=s, k1=float(k)) for n in (400, 1100) for k in k1s for s in range(10)]
    # 6N solves only where the planar state is a minimum in 3D: for k1/k3 <~ 1e-2 the stretched sheet's
    # compressed links make it a saddle (out-of-plane, wrinkling modes), see studies/RESULTS.md.
    check = [dict(n=400, seed=s, k1=k, k2=k2, planar=p) for k in (1e-1, 1.0, 1e1) for s in range(2)
             for k2 in (1e-3, 1.0) for p in (True, False)]
    lattice = [dict(n=n, seed=0, k1=k, lattice="triangular") for n in (460, 1100) for k in (1e-3, 1.0)]
    size = [dict(n=n, seed=s, k1=k, secant=False) for n in (400, 1100, 3000) for k in (1e-3, 1.0)
            for s in range(10)]
    return dict(main=main, check=check, lattice=lattice, size=size)


def lattice_bias(records: list[dict]) -> list[dict]:
    """Each gauge's E2D and nu2D on the triangular lattice against the exact values.

    ``width_convention`` = rows / (rows - 1): the stress is F over the y-extent, (rows - 1) row
    spacings, while the lattice's material width is rows row spacings.
    """
    out = []
    for r in records:
        res, row = r["result"], dict(n=r["result"]["n_particles"], k1=r["params"]["k1"])
        row["width_convention"] = res["n_rows"] / (res["n_rows"] - 1)
        for key in ("E2D", "E2D_middle", "E2D_lin", "E2D_middle_lin", "E2D_affine"):
            row[f"{key}_bias"] = res[key] / LATTICE_E2D - 1.0
        for key in ("nu2D", "nu2D_middle", "nu2D_lin", "nu2D_middle_lin", "nu2D_affine"):
            row[f"{key}_minus_exact"] = res[key] - LATTICE_NU2D
        out.append(row)
    return out


def size_series(records: list[dict]) -> list[dict]:
    """Tangent moduli by N (mean, std over seeds) and the fit ``E2D = E_inf + c / sqrt(N)`` per k1 and gauge."""
    rows = []
    for k1 in sorted({r["params"]["k1"] for r in records}):
        sel = [r for r in records if r["params"]["k1"] == k1]
        ns = sorted({r["params"]["n"] for r in sel})
        for key in ("E2D_lin", "E2D_middle_lin", "E2D_affine", "nu2D_affine"):
            means = [np.mean([r["result"][key] for r in sel if r["params"]["n"] == n]) for n in ns]
            stds = [np.std([r["result"][key] for r in sel if r["params"]["n"] == n], ddof=1) for n in ns]
            c, e_inf = np.polyfit(1 / np.sqrt(ns), means, 1)
            row = dict(k1=k1, value=key, infinite_size=float(e_inf), edge_coefficient=float(c))
            row.update({f"N{n}_mean": float(m) for n, m in zip(ns, means, strict=True)})
            row.update({f"N{n}_std": float(s) for n, s in zip(ns, stds, strict=True)})
            rows.append(row)
    return rows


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
    """Panels a (E2D) and b (nu2D) against k1/k3: secant (filled, solid), tangent with the same gauge
    (open, dashed) and with the affine gauge (dotted); the stretched-sheet inset."""
    import matplotlib.ticker

    plt = common.pyplot()

    fig, (a, b) = plt.subplots(1, 2, figsize=(12, 5))
    for n, marker in zip(sorted({r["n"] for r in rows}), "os^", strict=False):
        sel = [r for r in rows if r["n"] == n]
        k = np.array([r["k1"] for r in sel])
        for ax, v in ((a, "E2D"), (b, "nu2D")):
            line = ax.errorbar(k, [r[f"{v}_mean"] for r in sel], yerr=[r[f"{v}_std"] for r in sel],
                               fmt=marker + "-", ms=4, capsize=2,
                               label=f"N = {n}, secant 0 < F/F0 <= 3.2 ({sel[0]['count']} seeds)")
            colour = line[0].get_color()
            ax.plot(k, [r[f"{v}_lin_mean"] for r in sel], marker + "--", ms=5, mfc="none", color=colour,
                    label=f"N = {n}, tangent (F -> 0), same gauge")
            ax.plot(k, [r[f"{v}_affine_mean"] for r in sel], ":", color=colour, lw=1.5,
                    label=f"N = {n}, tangent, affine gauge (central band)")
    a.axhline(1.0, color="0.5", ls=":", lw=1, label="E2D = k3 (paper, k1 << k3)")
    b.axhline(1 / (2 * np.tan(np.pi / 3)), color="0.5", ls=":", lw=1, label="1/[2 tan(pi/3)] = 0.29 (paper)")
    b.axhline(0.0, color="k", lw=0.5)
    for ax in (a, b):
        ax.set_xscale("log")
        ax.set_xlabel("k1 / k3 (bend / stretch stiffness, in cell size^2)")
        ax.legend(fontsize=6, loc="lower left" if ax is b else "lower right")
    a.set_yscale("log")
    a.yaxis.set_major_formatter(matplotlib.ticker.ScalarFormatter())
    a.yaxis.set_minor_formatter(matplotlib.ticker.ScalarFormatter())
    a.set_ylabel("E2D / k3 (2D Young's modulus, dimensionless)")
    b.set_ylabel("nu2D (2D Poisson's ratio, dimensionless)")
    a.set_title("a  Young's modulus (mean +- std over seeds)", fontsize=9)
    b.set_title(f"b  Poisson's ratio; k2 changes nothing: max |dE2D| = {check['max_dE2D']:.1e}", fontsize=9)
    inset(a.inset_axes([0.03, 0.45, 0.36, 0.5]))
    fig.tight_layout()
    return fig


def table(rows: list[dict]) -> str:
    """The summary as text: secant and tangent moduli by N and k1/k3."""
    lines = [f"{'N':>5} {'k1/k3':>9} {'seeds':>5} {'E2D/k3':>16} {'E2D_lin':>8} {'E2D_aff':>8} {'nu2D':>16}"
             f" {'nu2D_lin':>8} {'nu2D_aff':>8} {'E2D_mid':>8} {'mid_lin':>8}"]
    for r in rows:
        lines.append(f"{r['n']:>5} {r['k1']:>9.3g} {r['count']:>5} {r['E2D_mean']:>8.4f} +- {r['E2D_std']:.4f}"
                     f" {r['E2D_lin_mean']:>8.4f} {r['E2D_affine_mean']:>8.4f}"
                     f" {r['nu2D_mean']:>8.4f} +- {r['nu2D_std']:.4f} {r['nu2D_lin_mean']:>8.4f}"
                     f" {r['nu2D_affine_mean']:>8.4f} {r['E2D_middle_mean']:>8.4f} {r['E2D_middle_lin_mean']:>8.4f}")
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
        ``records`` (main sweep), ``rows`` (summary by N, k1/k3), ``k2_check``, ``lattice`` (gauge
        bias rows), ``size`` (tangent moduli by N), and ``out``, ``png``, ``files``, ``wall_time``.
    """
    study = common.Study(NAME, quick, out)
    parts = grid(quick)
    params = [p for name in ("main", "check", "lattice", "size") for p in parts[name]]
    records = study.sweep(task, params, scheduler=scheduler, workers=workers, quiet=quiet)
    split, start = {}, 0
    for name in ("main", "check", "lattice", "size"):
        split[name] = records[start: start + len(parts[name])]
        start += len(parts[name])
    rows = study.summary(split["main"], ("n", "k1"), VALUES)
    check = k2_check(split["check"])
    study.table([check], "k2_check")
    lattice = lattice_bias(split["lattice"])
    study.table(lattice, "lattice")
    size = size_series(split["size"])
    study.table(size, "size")
    study.figure(figure(rows, check))
    return study.result(records=split["main"], rows=rows, k2_check=check, lattice=lattice, size=size)


def main(argv: list[str] | None = None) -> dict:
    """Command line: ``--quick``, ``--out``, ``--scheduler``, ``--workers``; prints the table."""
    args = common.parser(__doc__).parse_args(argv)
    res = run(**common.sweep_options(args))
    print(table(res["rows"]))
    for r in res["lattice"]:
        print("lattice", {k: round(v, 4) if isinstance(v, float) else v for k, v in r.items()})
    for r in res["size"]:
        print("size", {k: round(v, 4) if isinstance(v, float) else v for k, v in r.items()})
    c = res["k2_check"]
    print(f"k2 check ({c['runs']} runs, {c['solved_3d']} of them 6N solves with twist, k2 in {{1e-3, 1}}): "
          f"max |dE2D| = {c['max_dE2D']:.2e}, max |dnu2D| = {c['max_dnu2D']:.2e}")
    common.print_done(res)
    return res


if __name__ == "__main__":
    main()
