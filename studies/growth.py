"""Growth: a disc of dividing cells inside a sheet, with link plasticity.

Scene: a stress-free random sheet (:func:`equitissue.random_sheet`, N
particles, side ``L = sqrt(N)``); the cells within ``0.2 L`` of its centre are
``cell_type`` 1 and divide (:class:`equitissue.Division`, random axis in the
plane, daughters 0.5 d0 apart, rate ``r`` per cell, daughters of type 1 too);
the others never divide. Two boundaries: ``free`` (no loads) and ``clamped``
(the particles within 1 d0 of the square's edge are ``cell_type`` 2 and their
translations are fixed). Link plasticity (removal, insertion, rest-length
process; paper defaults, :mod:`equitissue.plasticity`) is on (``plastic``) or
off (``elastic``: removal and insertion rates 0, the rest-length process kept),
to tell what the link events do; ``control`` is ``plastic`` without divisions
(what the link events and the rest-length noise alone do to the measures).

Two phases: growth (divisions at rate ``r`` for ``t_grow``), then relaxation
(no divisions, ``t_relax``). The run is done in segments of ``interval``
seconds, each a :class:`~equitissue.plasticity.Plasticity` run from the last
state (``d0`` fixed to the initial mean rest length; the seed of segment ``k``
is ``1000 seed + k``), so every sample has the whole tissue.

Measured at each sample (:func:`measures`):

* ``n_cells``, ``n_patch`` (cells of type 1);
* ``patch_tension``: mean cell tension ``p`` of the patch
  (:func:`equitissue.mechanics.cell_tension`, ``F0 d0``, tension positive);
* ``ring_radial``, ``ring_hoop``: the mean radial and tangential (hoop)
  virial stress of the type-0 cells within 2 d0 outside the patch (radius
  ``R = sqrt(2) r_g``, ``r_g`` the patch's radius of gyration, about its
  centroid);
* ``energy``: the elastic energy of all links (``F0 d0``);
* ``patch_radius`` (``R``), ``patch_aspect`` (``sqrt`` of the ratio of the
  patch's gyration-tensor eigenvalues, 1 for a disc), ``sheet_area`` (convex
  hull of all particles, ``d0^2``).

Run: ``python studies/growth.py [--quick] [--workers N] [--scheduler ADDR] [--out DIR] [--n N] [--seeds S]``
Writes ``results/growth/`` (``--quick``: ``results/quick/growth/``): ``runs.jsonl``,
``runs.csv``, ``series.csv`` (the measures against time per scene and
plasticity, means over seeds), ``summary.csv`` (end of growth and end of
relaxation), ``growth.png`` and ``growth_series.pvd`` (+ one ``.vtu`` per
sample: the first seed of the free plastic run, for ParaView). Full: N = 400,
2 seeds, rate 0.01/s, 120 s growth and 120 s relaxation, sampled every 10 s.
Quick: N = 100, free sheet, plastic and elastic, 1 seed, rate 0.03/s, 30 s
growth and 10 s relaxation, sampled every 10 s (seconds).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
from scipy.spatial import ConvexHull

import equitissue as et
from equitissue.io.arguments import positive_int
from equitissue.mechanics import cell_stress, cell_tension
from equitissue.plasticity import Plasticity, PlasticityParams, builtin_events, pinned_blas_threads

sys.path.insert(0, str(Path(__file__).resolve().parent))
import common  # noqa: E402

NAME = "growth"
#: Cell types: the surrounding sheet, the dividing patch, the clamped rim.
SHEET, PATCH, RIM = 0, 1, 2
#: Full and quick plans: sheet size, seeds, division rate (1/s), growth and relaxation time, sampling (s).
#: ``groups``: the (boundary, mode) pairs run.
PLAN = dict(n=400, seeds=2, rate=0.01, t_grow=120.0, t_relax=120.0, interval=10.0,
            groups=(("free", "plastic"), ("free", "elastic"), ("free", "control"),
                    ("clamped", "plastic"), ("clamped", "elastic")))
QUICK_PLAN = dict(n=100, seeds=1, rate=0.03, t_grow=30.0, t_relax=10.0, interval=10.0,
                  groups=(("free", "plastic"), ("free", "elastic")))
#: What each mode changes: link events off (``elastic``), or no divisions (``control``).
MODES = {"plastic": ({}, True), "elastic": (dict(removal_rate=0.0, insertion_rate=0.0), True),
         "control": ({}, False)}
STYLES = {"plastic": "-", "elastic": "--", "control": ":"}


# ----------------------------------------------------------------- scene
def scene(n: int, seed: int, boundary: str) -> tuple[et.Tissue, et.Loads]:
    """The sheet with its patch (and rim) labelled, and its loads."""
    sheet = et.random_sheet(n, seed=seed)
    xy = sheet.positions[:, :2]
    centre = 0.5 * (xy.min(axis=0) + xy.max(axis=0))
    side = float((xy.max(axis=0) - xy.min(axis=0)).max())
    sheet.cell_type[np.linalg.norm(xy - centre, axis=1) < 0.2 * side] = PATCH
    if boundary == "clamped":
        edge = ((xy - xy.min(axis=0)) < 1.0).any(axis=1) | ((xy.max(axis=0) - xy) < 1.0).any(axis=1)
        sheet.cell_type[edge] = RIM
    elif boundary != "free":
        raise ValueError(f"boundary must be 'free' or 'clamped', not {boundary!r}")
    return sheet, loads_of(sheet)


def loads_of(tissue: et.Tissue) -> et.Loads:
    """No loads, but the rim (type 2) held in place (its translations fixed)."""
    loads = et.Loads(tissue)
    rim = np.flatnonzero(tissue.cell_type == RIM)
    return loads.fix(rim, "xyz") if len(rim) else loads


# ----------------------------------------------------------------- measures
def measures(tissue: et.Tissue) -> dict:
    """The measures of the module docstring for one state."""
    patch = tissue.cell_type == PATCH
    xy = tissue.positions[:, :2]
    c = xy[patch].mean(axis=0)
    G = np.cov((xy[patch] - c).T, bias=True)
    lam = np.linalg.eigvalsh(G)
    R = float(np.sqrt(2.0 * lam.sum()))
    d = xy - c
    r = np.linalg.norm(d, axis=1)
    e_r = np.zeros((tissue.n_particles, 3))
    e_r[:, :2] = d / np.maximum(r, 1e-12)[:, None]
    e_t = np.stack([-e_r[:, 1], e_r[:, 0], np.zeros(len(r))], axis=1)
    S = cell_stress(tissue)
    ring = (tissue.cell_type == SHEET) & (r > R) & (r < R + 2.0)
    p = cell_tension(tissue)
    return dict(n_cells=int(tissue.n_particles), n_patch=int(patch.sum()), patch_tension=float(p[patch].mean()),
                ring_radial=float(np.einsum("ki,kij,kj->k", e_r, S, e_r)[ring].mean()),
                ring_hoop=float(np.einsum("ki,kij,kj->k", e_t, S, e_t)[ring].mean()),
                energy=float(et.energy(tissue)), patch_radius=R, patch_aspect=float(np.sqrt(lam[1] / lam[0])),
                sheet_area=float(ConvexHull(xy).volume), n_links=int(tissue.n_links))


# ----------------------------------------------------------------- one run
def plasticity(params: PlasticityParams, divide: et.Division | None) -> Plasticity:
    """The built-in link events (constants from ``params``) and, while growing, the divisions."""
    return Plasticity(params, events=[*builtin_events(), *([] if divide is None else [divide])])


def task(n: int, seed: int, boundary: str, mode: str, rate: float, t_grow: float, t_relax: float,
         interval: float, vtk: str = "") -> dict:
    """One growth run (sweep task): growth, then relaxation, in segments of ``interval`` (module docstring)."""
    tissue, loads = scene(n, seed, boundary)
    rest, divides = MODES[mode]
    params = PlasticityParams(d0=float(tissue.rest_length.mean()), **rest)
    divide = et.Division(rate, cell_types=[PATCH]) if divides else None
    t0 = time.perf_counter()
    with pinned_blas_threads(1):
        tissue = et.equilibrate(tissue, loads).tissue
        series, frames, events, now = [dict(time=0.0, **measures(tissue))], [(0.0, tissue)], 0, 0.0
        n_steps = int(round((t_grow + t_relax) / interval))
        for k in range(n_steps):
            growing = divide is not None and now < t_grow - 1e-9
            run = plasticity(params, divide if growing else None).run(
                tissue, loads, until=interval, seed=1000 * seed + k, progress=False)
            tissue, now, events = run.tissue, now + interval, events + run.n_events
            loads = loads_of(tissue)
            series.append(dict(time=now, **measures(tissue)))
            frames.append((now, tissue))
    files = [str(et.vtk.write_series(vtk, frames))] if vtk else []
    final = tissue
    return dict(series=series, events=events, wall=time.perf_counter() - t0, vtk=files,
                final_positions=final.positions[:, :2].tolist(), final_links=final.links.tolist(),
                final_types=final.cell_type.tolist())


# ----------------------------------------------------------------- analysis
def _at(series: list[dict], t: float) -> dict:
    return min(series, key=lambda s: abs(s["time"] - t))


def analyse(records: list[dict], t_grow: float) -> tuple[list[dict], list[dict]]:
    """Summary rows (end of growth, end of relaxation) and mean series per (boundary, mode)."""
    rows, series = [], []
    groups = sorted({(r["params"]["boundary"], r["params"]["mode"]) for r in records})
    keys = [k for k in records[0]["result"]["series"][0] if k != "time"]
    for boundary, mode in groups:
        runs = [r["result"] for r in records if (r["params"]["boundary"], r["params"]["mode"]) == (boundary, mode)]
        for k, sample in enumerate(runs[0]["series"]):
            row = dict(boundary=boundary, mode=mode, time=sample["time"])
            row.update({key: float(np.mean([r["series"][k][key] for r in runs])) for key in keys})
            series.append(row)
        for phase, t in (("grown", t_grow), ("relaxed", runs[0]["series"][-1]["time"])):
            row = dict(boundary=boundary, mode=mode, phase=phase, time=t, runs=len(runs))
            for key in keys:
                values = [_at(r["series"], t)[key] for r in runs]
                row[f"{key}_mean"] = float(np.mean(values))
                row[f"{key}_std"] = float(np.std(values, ddof=1)) if len(values) > 1 else 0.0
            row["events_mean"] = float(np.mean([r["events"] for r in runs]))
            row["wall_mean_s"] = float(np.mean([r["wall"] for r in runs]))
            rows.append(row)
    return rows, series


def figure(records: list[dict], series: list[dict], t_grow: float):
    """Patch size, patch tension, ring stresses, energy, and the final free plastic state."""
    from matplotlib.collections import LineCollection

    plt = common.pyplot()
    fig, axes = plt.subplots(2, 3, figsize=(15, 8.5))
    panels = (("n_patch", "cells in the patch"), ("patch_tension", "patch tension p (F0 d0)"),
              ("ring_hoop", "ring hoop stress (F0 d0)"), ("ring_radial", "ring radial stress (F0 d0)"),
              ("energy", "elastic energy (F0 d0)"))
    groups = sorted({(s["boundary"], s["mode"]) for s in series})
    for ax, (key, label) in zip(axes.flat, panels, strict=False):
        for boundary, mode in groups:
            pts = [s for s in series if (s["boundary"], s["mode"]) == (boundary, mode)]
            ax.plot([s["time"] for s in pts], [s[key] for s in pts], STYLES[mode], label=f"{boundary}, {mode}",
                    color="tab:blue" if boundary == "free" else "tab:orange")
        ax.axvline(t_grow, color="0.7", lw=0.8)
        ax.set(xlabel="t (s)", ylabel=label)
    axes.flat[0].legend(fontsize=8)
    pick = next(r for r in records if r["params"]["mode"] == "plastic")
    res = pick["result"]
    pos, links = np.asarray(res["final_positions"]), np.asarray(res["final_links"], int)
    types = np.asarray(res["final_types"])
    ax = axes.flat[5]
    ax.add_collection(LineCollection(pos[links], lw=0.4, color="0.4"))
    for ty, colour in ((SHEET, "tab:blue"), (PATCH, "tab:red"), (RIM, "k")):
        ax.plot(*pos[types == ty].T, ".", ms=3, color=colour)
    ax.set_aspect("equal")
    ax.set_title(f"end, {pick['params']['boundary']} plastic, seed {pick['params']['seed']}", fontsize=9)
    fig.tight_layout()
    return fig


def grid(quick: bool, n: int | None = None, seeds: int | None = None) -> tuple[list[dict], dict]:
    """Sweep points ((boundary, mode) group x seed) and the plan used."""
    plan = dict(QUICK_PLAN if quick else PLAN)
    plan["n"] = n or plan["n"]
    plan["seeds"] = seeds or plan["seeds"]
    points = [dict(n=plan["n"], seed=s, boundary=b, mode=m, rate=plan["rate"], t_grow=plan["t_grow"],
                   t_relax=plan["t_relax"], interval=plan["interval"])
              for b, m in plan["groups"] for s in range(1, plan["seeds"] + 1)]
    return points, plan


def run(quick: bool = False, out: Path | None = None, *, scheduler=None, workers: int | None = None,
        quiet: bool = False, n: int | None = None, seeds: int | None = None) -> dict:
    """Run the study (:mod:`common` outputs).

    Parameters
    ----------
    quick : bool
        N = 100, free sheet, plastic and elastic, 1 seed, 30 s growth and 10 s relaxation (seconds).
    out : Path, optional
        Output folder (default ``results/growth/``, quick ``results/quick/growth/``).
    scheduler, workers, quiet
        Sweep options (:func:`equitissue.sweep.run_sweep`).
    n, seeds : int, optional
        Sheet size and seeds per group (default 400 and 2; quick 100 and 1).

    Returns
    -------
    dict
        ``records``, ``rows`` (end of growth and of relaxation per boundary and mode),
        ``series``, and ``out``, ``png``, ``files``, ``wall_time``.
    """
    study = common.Study(NAME, quick, out)
    points, plan = grid(quick, n, seeds)
    first = next(i for i, p in enumerate(points) if p["boundary"] == "free" and p["mode"] == "plastic")
    points[first]["vtk"] = str(study.path(f"{NAME}_series.pvd"))
    records = study.sweep(task, points, scheduler=scheduler, workers=workers, quiet=quiet)
    rows, series = analyse(records, plan["t_grow"])
    study.table(series, "series")
    study.table(rows, "summary")
    study.figure(figure(records, series, plan["t_grow"]), dpi=130)
    vtk = [Path(f) for r in records for f in r["result"]["vtk"]]
    study.files.extend(p for f in vtk for p in [f, *sorted(f.parent.glob(f"{f.stem}_*.vtu"))])
    return study.result(records=records, rows=rows, series=series, plan=plan)


def main(argv: list[str] | None = None) -> dict:
    """Command line: the common options and ``--n``, ``--seeds``; prints the summary."""
    parser = common.parser(__doc__)
    parser.add_argument("--n", type=positive_int, default=None, help="particles (default 400, quick 100)")
    parser.add_argument("--seeds", type=positive_int, default=None, help="seeds per group (default 2, quick 1)")
    args = parser.parse_args(argv)
    res = run(**common.sweep_options(args), n=args.n, seeds=args.seeds)
    common.print_rows(res["rows"], 4)
    common.print_done(res)
    return res


if __name__ == "__main__":
    main()
