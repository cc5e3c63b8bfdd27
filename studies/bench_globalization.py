"""Newton's globalisation on non-convex scenes: trust region against line search.

The scenes of the stability issue where the Hessian is indefinite or the
path strongly nonlinear: in-plane shear of the 1100-cell sheet (k1 = k2 =
0.01 k3) at 5 / 10 / 20 F0, and 3D plate bending of a 1e4-cell sheet with
tip loads 1e-4 / 1e-3 / 1e-2 F0; plus, so that nothing gets slower, the
paper's scenes that were already easy (uniaxial F0 and shear F0 at 1100
cells, plate bending 0.01 F0 at 400). Each case is solved by three methods
(:data:`METHODS`), alternately, ``--repeat`` times, each with a fresh
workspace and the library defaults otherwise (tol 1e-10, load stepping only
if the direct solve fails): ``line-search`` (PSD-projected / damped steps
with a line search on ``Pi``, linear position updates: the method of the
first sessions), ``trust-region`` (Steihaug-CG on the exact Hessian, linear
position updates) and ``default`` (trust region with corotational position
updates, :mod:`equitissue.solvers.corotation`). Large shear has several
stable equilibria; for the shear cases the equilibrium connected to the
start along the load path is computed once (increments of ``PATH_STEP``
F0, each solved from the last) and every result says whether it is that
one (``on_path``: ``Pi`` equal to 1e-9 relative). After each solve one CHOLMOD
numeric refactorisation of the final state's matrix is timed (best of 3);
the cost is reported as wall time over the median of those refactorisations
(both methods, one unit per case: refactorisation-equivalents), min /
median / max over the repeats, with
iterations, numeric factorisations, whether it converged and whether the
result is stable, and the load average before and after.

``--fold``: instead, where the shear's branch connected to the start ends (pseudo-arclength
continuation until it loses stability: a limit point), how local its critical mode is, and what
Newton's load path (increments of ``PATH_STEP``) reaches one increment beyond (:func:`fold`;
writes ``fold.json``).

``--path``: instead, the shear cases (1, 5, 10, 20 F0; quick: 300 cells at 1 and 2 F0) solved
along the branch from the start (``equilibrate(..., continuation="path")``) beside the direct
solve, ``--repeat`` times alternately: where the branch ends (F0), its points, wall time min /
median / max, and whether the direct solve's message flags iterates with a Hessian that is not
positive definite (:func:`branch_check`; writes ``path.csv``).

Run: ``.venv/bin/python studies/bench_globalization.py [--repeat 3] [--quick] [--cases shear,uniaxial] [--fold|--path]``
Writes ``results/bench_globalization/globalization.csv`` (``--quick``:
small sheets, one repeat, into ``results/quick/bench_globalization/``;
``--cases``: only those scenes, into ``globalization_<scenes>.csv``).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

import equitissue as et
from equitissue.io.arguments import positive_int
from equitissue.solvers import threads

sys.path.insert(0, str(Path(__file__).resolve().parent))
import common  # noqa: E402
from bench_newton import refactor_time  # noqa: E402

#: Method name -> options of ``equilibrate``.
METHODS = {"line-search": dict(globalization="line-search", corotational=False),
           "trust-region": dict(corotational=False),
           "default": {}}
#: Load increment (F0) of the load path that decides which of several equilibria is the one asked for.
PATH_STEP = 0.25


def cases(quick: bool) -> list[dict]:
    """The scenes: name, sheet size, scene and load in F0."""
    if quick:
        return [dict(scene="shear", n=300, load=8.0), dict(scene="plate_bending", n=300, load=1e-2)]
    hard = [dict(scene="shear", n=1100, load=f) for f in (5.0, 10.0, 20.0)]
    hard += [dict(scene="plate_bending", n=10_000, load=f) for f in (1e-4, 1e-3, 1e-2)]
    easy = [dict(scene="uniaxial", n=1100, load=1.0), dict(scene="shear", n=1100, load=1.0),
            dict(scene="plate_bending", n=400, load=1e-2)]
    return hard + easy


def select(rows: list[dict], scenes: str | None) -> list[dict]:
    """The cases whose scene is one of the comma-separated ``scenes`` (all if None).

    Raises
    ------
    ValueError
        A name is no scene of :func:`cases`.
    """
    if scenes is None:
        return rows
    wanted = {name.strip() for name in scenes.split(",") if name.strip()}
    unknown = wanted - {row["scene"] for row in rows}
    if unknown:
        raise ValueError(f"--cases: no such scene {sorted(unknown)}; known: {sorted({r['scene'] for r in rows})}")
    return [row for row in rows if row["scene"] in wanted]


def refactorisation(tissue, loads, planar: bool) -> float:
    """Best of 3 CHOLMOD numeric refactorisations of the matrix at ``tissue`` (s; ``bench_newton.refactor_time``)."""
    K, _ = et.stiffness_matrix(tissue, loads, planar=planar)
    return refactor_time(K, repeat=3)


def solve(sheet, loads, method: str) -> dict:
    """One timed solve, and one refactorisation timed at its final state."""
    t0 = time.perf_counter()
    r = et.equilibrate(sheet, loads, workspace=et.Workspace(), **METHODS[method])
    wall = time.perf_counter() - t0
    refactor = refactorisation(r.tissue, loads, r.planar)
    return dict(wall_s=wall, refactor_s=refactor, iterations=r.iterations,
                factorizations=r.stats["factorizations"] + r.stats["failed_factorizations"],
                load_steps=r.stats.get("load_steps", 0), converged=r.converged, stable=r.stable,
                energy=float(r.energy))


def load_path(sheet, scene: str, load: float):
    """Load in increments of ``PATH_STEP`` F0, each solved from the last.

    Returns
    -------
    (Equilibrium, Loads) or None
        The last increment's result and its full loads; None if an increment did not converge.
    """
    unit, current, last = et.force_unit(sheet), sheet, None
    for f in np.arange(PATH_STEP, load + 1e-9, PATH_STEP):
        full = getattr(et.scenes, scene)(sheet, force=f * unit)
        loads = et.Loads(current, forces=full.forces, free_translation=full.free_translation,
                         free_rotation=full.free_rotation)
        r = et.equilibrate(current, loads, continuation=False)
        if not r.converged:
            return None
        current, last = r.tissue, (r, full)
    return last


def load_path_energy(sheet, scene: str, load: float) -> float | None:
    """``Pi`` of the equilibrium reached by :func:`load_path` (None if an increment fails)."""
    reached = load_path(sheet, scene, load)
    if reached is None:
        return None
    r, full = reached
    return float(et.energy(r.tissue) - np.sum(full.forces * r.tissue.positions))


def measure(case: dict, repeat: int, methods: tuple[str, ...] = tuple(METHODS)) -> list[dict]:
    """The methods, alternately, ``repeat`` times; one row per method."""
    sheet = et.random_sheet(case["n"], seed=0, k1=0.01, k2=0.01)
    loads = getattr(et.scenes, case["scene"])(sheet, force=case["load"] * et.force_unit(sheet))
    path = load_path_energy(sheet, case["scene"], case["load"]) if case["scene"] == "shear" else None
    runs = {m: [] for m in methods}
    for _ in range(repeat):
        for m in methods:
            runs[m].append(solve(sheet, loads, m))
    # one unit for both methods: the median of every refactorisation timed for this case
    unit = float(np.median([x["refactor_s"] for m in methods for x in runs[m]]))
    rows = []
    for m in methods:
        eq = np.array([x["wall_s"] for x in runs[m]]) / unit
        wall = np.array([x["wall_s"] for x in runs[m]])
        last = runs[m][-1]
        rows.append(dict(case, method=m, equivalents_min=eq.min(), equivalents_median=np.median(eq),
                         equivalents_max=eq.max(), wall_median_s=np.median(wall),
                         refactor_median_ms=1e3 * unit,
                         iterations=last["iterations"], factorizations=last["factorizations"],
                         load_steps=last["load_steps"],
                         converged=all(x["converged"] for x in runs[m]),
                         stable=all(x["stable"] for x in runs[m]),
                         on_path=None if path is None else all(
                             abs(x["energy"] - path) <= 1e-9 * abs(path) for x in runs[m])))
    return rows


def fold(n: int = 1100, stop: float = 20.0) -> dict:
    """Where the shear's branch connected to the start ends, and what Newton's load path does beyond.

    Pseudo-arclength continuation (:func:`equitissue.continuation`, planar, ``stable_only``) of the
    shear scene of :func:`measure` from 0 towards ``stop`` F0 stops where the branch loses
    stability. At its last stable point the lowest Hessian mode (the result's stability report)
    is measured for how local it is (participation ratio, share within 5 cell sizes of the most
    compressed link); then the increments of :func:`load_path` are solved to the first
    multiple of ``PATH_STEP`` past that load.

    Parameters
    ----------
    n : int
        Cells.
    stop : float
        Largest load tried, F0.

    Returns
    -------
    dict
        ``limit`` (F0, None if the branch stayed stable up to ``stop``), the critical mode's
        ``lowest_eigenvalue``, ``participation`` (cells), ``within_5`` (share of the mode), the
        most compressed link's strain there (``min_strain``) and its height over the sheet
        (``link_y_fraction``); ``beyond`` (the next increment's load), whether Newton converged
        there to a stable state, its ``min_strain_beyond``, and ``jump``: the largest particle
        displacement between the last stable point and that state (cell sizes).
    """
    sheet = et.random_sheet(n, seed=0, k1=0.01, k2=0.01)
    unit = et.force_unit(sheet)
    path = et.continuation(sheet, lambda s: et.scenes.shear(sheet, force=s * unit), 0.0, stop, planar=True,
                           progress=False, step=PATH_STEP, stable_only=True)
    if path.stable.all():
        return dict(n=n, limit=None, message=path.message)
    last = int(np.flatnonzero(path.stable)[-1])
    s, state = float(path.parameter[last]), path.states[last]
    r = et.equilibrate(state, et.scenes.shear(sheet, force=s * unit))
    strain = state.link_lengths() / state.rest_length - 1.0
    worst = int(np.argmin(strain))
    centre = state.positions[state.links[worst]].mean(axis=0)
    weight = (r.stability.mode[:, :2] ** 2).sum(axis=1)
    weight /= weight.sum()
    near = np.linalg.norm(state.positions[:, :2] - centre[:2], axis=1) < 5.0
    y = state.positions[:, 1]
    beyond = PATH_STEP * (np.floor(s / PATH_STEP) + 1.0)
    row = dict(n=n, limit=s, converged_at_limit=bool(r.converged), stable_at_limit=r.stable,
               lowest_eigenvalue=float(r.stability.lowest_eigenvalue), participation=float(1.0 / (weight**2).sum()),
               within_5=float(weight[near].sum()), min_strain=float(strain[worst]),
               link_y_fraction=float((centre[1] - y.min()) / np.ptp(y)), beyond=float(beyond))
    reached = load_path(sheet, "shear", beyond)
    if reached is None:
        return dict(row, converged_beyond=False)
    after = reached[0].tissue
    return dict(row, converged_beyond=True, stable_beyond=reached[0].stable,
                min_strain_beyond=float((after.link_lengths() / after.rest_length - 1.0).min()),
                jump=float(np.linalg.norm(after.positions - state.positions, axis=1).max()))


def branch_check(n: int, loads_f0: tuple[float, ...], repeat: int) -> list[dict]:
    """``equilibrate(..., continuation="path")`` on the shear cases, beside the direct solve.

    For every load (F0) of the shear scene of :func:`measure`, ``repeat`` times alternately: the
    direct solve (default options; does its message flag iterates with a Hessian that is not
    positive definite?) and the solve along the branch from the start (where that branch ends,
    in F0, its continuation points, wall time).

    Returns
    -------
    list of dict
        One row per load: ``path_reason``, ``path_end_f0`` (the load where the branch's last
        stable point is), ``path_points``, ``path_wall_min/median/max_s``, ``direct_converged``,
        ``direct_stable``, ``direct_flagged``, ``direct_wall_median_s``.
    """
    sheet = et.random_sheet(n, seed=0, k1=0.01, k2=0.01)
    rows = []
    for f in loads_f0:
        loads = et.scenes.shear(sheet, force=f * et.force_unit(sheet))
        direct_walls, path_walls = [], []
        for _ in range(repeat):
            direct, wall = _timed(sheet, loads)
            direct_walls.append(wall)
            along, wall = _timed(sheet, loads, continuation="path")
            path_walls.append(wall)
        w = np.array(path_walls)
        rows.append(dict(n=n, load=f, path_reason=along.reason.name, path_converged=along.converged,
                         path_end_f0=f * along.stats["path_reached"], path_points=along.stats["path_points"],
                         path_wall_min_s=w.min(), path_wall_median_s=float(np.median(w)), path_wall_max_s=w.max(),
                         direct_converged=direct.converged, direct_stable=direct.stable,
                         direct_flagged=bool(direct.stats.get("indefinite_iterates")),
                         direct_wall_median_s=float(np.median(direct_walls))))
    return rows


def _timed(sheet, loads, **options):
    """``(equilibrate(sheet, loads, **options), its wall time in s)``."""
    t0 = time.perf_counter()
    result = et.equilibrate(sheet, loads, **options)
    return result, time.perf_counter() - t0


def _main_path(args) -> list[dict]:
    """``--path``: :func:`branch_check` on the shear cases, printed and written to ``path.csv``."""
    load0 = os.getloadavg()
    rows = branch_check(300 if args.quick else 1100, (1.0, 2.0) if args.quick else (1.0, 5.0, 10.0, 20.0),
                        1 if args.quick else args.repeat)
    out = common.output_dir("bench_globalization", args.quick, args.out)
    et.sweep.to_csv(rows, out / "path.csv")
    print(f"load average before: {load0[0]:.2f} {load0[1]:.2f} {load0[2]:.2f}, after: "
          + " ".join(f"{x:.2f}" for x in os.getloadavg()))
    for row in rows:
        print(f"shear N={row['n']} F={row['load']:g} F0: along the branch {row['path_reason']}, its end at "
              f"{row['path_end_f0']:.4f} F0, {row['path_points']} points, "
              f"{row['path_wall_min_s']:.2f} / {row['path_wall_median_s']:.2f} / {row['path_wall_max_s']:.2f} s; "
              f"direct: converged={row['direct_converged']} stable={row['direct_stable']} "
              f"flagged={row['direct_flagged']} {row['direct_wall_median_s']:.3f} s", flush=True)
    print(f"wrote {out / 'path.csv'}")
    return rows


def _main_fold(args) -> list[dict]:
    """``--fold``: :func:`fold`, printed and written to ``fold.json``."""
    row = fold(300 if args.quick else 1100, 8.0 if args.quick else 20.0)
    out = common.output_dir("bench_globalization", args.quick, args.out)
    (out / "fold.json").write_text(json.dumps(row, indent=1) + "\n")
    for key, value in row.items():
        print(f"{key:>20}: {value}")
    print(f"wrote {out / 'fold.json'}")
    return [row]


def main(argv: list[str] | None = None) -> list[dict]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=positive_int, default=3)
    ap.add_argument("--quick", action="store_true", help="small sheets, one repeat (a smoke run)")
    ap.add_argument("--out", type=Path, default=None, help="output folder")
    ap.add_argument("--cases", default=None,
                    help="only these scenes, comma separated (e.g. 'shear,uniaxial' or 'plate_bending')")
    ap.add_argument("--methods", default=",".join(METHODS), help=f"comma separated, of {', '.join(METHODS)}")
    ap.add_argument("--fold", action="store_true",
                    help="instead: where the shear's branch from the start ends (continuation) and Newton beyond")
    ap.add_argument("--path", action="store_true",
                    help="instead: the shear cases solved along the branch from the start (continuation='path')")
    args = ap.parse_args(argv)
    if args.path:
        return _main_path(args)
    if args.fold:
        return _main_fold(args)
    methods = tuple(m.strip() for m in args.methods.split(",") if m.strip())
    if not methods or set(methods) - set(METHODS):
        ap.error(f"--methods: unknown {sorted(set(methods) - set(METHODS))}; known: {', '.join(METHODS)}")
    out = common.output_dir("bench_globalization", args.quick, args.out)
    repeat = 1 if args.quick else args.repeat
    load0 = os.getloadavg()
    print(f"load average before: {load0[0]:.2f} {load0[1]:.2f} {load0[2]:.2f}; threads: {threads.platform()}")
    rows = []
    for case in select(cases(args.quick), args.cases):
        for row in measure(case, repeat, methods):
            rows.append(row)
            print(f"{row['scene']:>13} N={row['n']:>6} F={row['load']:<7g} {row['method']:>12}: "
                  f"{row['equivalents_min']:7.1f} / {row['equivalents_median']:7.1f} / {row['equivalents_max']:7.1f} "
                  f"refact-eq (min/median/max), {row['wall_median_s']:.3f} s, "
                  f"refact {row['refactor_median_ms']:.2f} ms, "
                  f"{row['iterations']} it, {row['factorizations']} factorisations, {row['load_steps']} load steps, "
                  f"converged={row['converged']}, stable={row['stable']}, on load path={row['on_path']}", flush=True)
    load1 = os.getloadavg()
    print(f"load average after: {load1[0]:.2f} {load1[1]:.2f} {load1[2]:.2f}")
    path = out / ("globalization.csv" if args.cases is None else f"globalization_{args.cases.replace(',', '_')}.csv")
    et.sweep.to_csv(rows, path)
    print(f"wrote {path}")
    return rows


if __name__ == "__main__":
    main()
