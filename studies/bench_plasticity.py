"""Throughput of the plasticity layer at tissue scale (issue 13, "Measure first").

Two scenes, each at N = 1100, 1e4 and 1e5 cells, paper defaults, BLAS pinned to one thread:

* ``fig5``: the Fig. 5 relaxation, a random sheet stretched by ``F = 3.2 F0`` per side (scaled
  with the width, ``sqrt(N / 1100)``, for larger sheets) to elastic equilibrium, then clamped
  (eq ``fix1``, :func:`equitissue.scenes.clamp`);
* ``fig8``: the Fig. 8 scene, a free stress-free sheet under isotropic plasticity.

For every run (seeds 1, 2, 3; the same seeds before and after a change, so the trajectories, and
the work, are the same) it reports events per wall second, simulated seconds per wall second, and
the cost of one event in refactorisation-equivalents: the step's wall time divided by one CHOLMOD
numeric refactorisation (``Factor.cholesky_inplace``, median of several) of the run's own matrix,
the planar Hessian on the run's sparsity pattern (links plus Delaunay pairs closer than
``d_max (1 + margin)``, extra pairs as zero entries; shifted by ``1e-8`` of its mean diagonal so
that the free sheet's singular matrix factorises: the same work), timed in the same process
before and after the run. The cost is split into the phases the engine records
(:data:`equitissue.plasticity.state.PHASES`): removal rates, insertion candidates (Delaunay),
insertion rates, the re-equilibration's phases (set-up, kernels, assembly, factorisation,
solve, line search, the rest of the solve), the rigid-motion gauge and bookkeeping.
Each figure is given as min / median / max over the runs; ``uptime``'s load averages before
and after each run are recorded beside it (the machine is shared).

    .venv/bin/python studies/bench_plasticity.py                 # N = 1100, 1e4, 1e5; both scenes
    .venv/bin/python studies/bench_plasticity.py --sizes 1100,10000 --runs 3
    .venv/bin/python studies/bench_plasticity.py --quick         # N = 300, seconds
    .venv/bin/python studies/bench_plasticity.py --threads       # BLAS threads vs bit-reproducibility
    .venv/bin/python studies/bench_plasticity.py --profile fig8:1100:200   # finer split (cProfile)

Writes ``results/bench_plasticity/runs.csv`` (one row per run), ``summary.csv`` and
``summary.md`` (min / median / max per scene and size); ``--quick`` writes to
``results/quick/bench_plasticity/``.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import scipy.sparse as sp

import equitissue as et
from equitissue.build import delaunay_links
from equitissue.io.arguments import positive_finite, positive_int
from equitissue.plasticity import Plasticity, PlasticityParams, pinned_blas_threads
from equitissue.plasticity.observers import Observers
from equitissue.plasticity.state import PHASES

sys.path.insert(0, str(Path(__file__).resolve().parent))
import common  # noqa: E402

NAME = "bench_plasticity"
SCENES = ("fig5", "fig8")
#: Events per run by size (the full run); 1e5 runs are short (each event there takes seconds).
EVENTS = {1100: 300, 10000: 60, 100000: 8}
QUICK = dict(sizes=(300,), events={300: 40}, runs=3)


def scene(name: str, n: int, seed: int = 0) -> tuple[et.Tissue, et.Loads | None]:
    """The ``fig5`` (stretched, clamped) or ``fig8`` (free, stress-free) scene with ``n`` cells.

    Parameters
    ----------
    name : {"fig5", "fig8"}
        The scene.
    n : int
        Number of cells.
    seed : int
        Seed of :func:`equitissue.random_sheet`.

    Returns
    -------
    tissue : Tissue
        The start of the plastic run.
    loads : Loads or None
        Clamps (``fig5``) or None (free sheet).

    Raises
    ------
    ValueError
        ``name`` is not one of :data:`SCENES`.
    """
    if name not in SCENES:
        raise ValueError(f"scene must be one of {SCENES}, got {name!r}")
    sheet = et.random_sheet(n, seed=seed)
    if name == "fig8":
        return sheet, None
    force = 3.2 * et.force_unit(sheet) * np.sqrt(n / 1100.0)
    stretched = et.equilibrate(sheet, et.scenes.uniaxial(sheet, force=force), raise_on_failure=True).tissue
    return stretched, et.scenes.clamp(stretched)


def with_pattern_links(tissue: et.Tissue, params: PlasticityParams) -> et.Tissue:
    """A copy of ``tissue`` with the run's candidate pairs added as zero-stiffness links.

    Its stiffness matrix has the sparsity pattern a plastic run factorises (the links plus every
    pair within ``d_max (1 + pattern_margin)``), with zeros where no link is.

    Parameters
    ----------
    tissue : Tissue
        The state.
    params : PlasticityParams
        ``d_max`` and ``pattern_margin`` of the run's pattern.

    Returns
    -------
    Tissue
    """
    near = delaunay_links(tissue.positions, params.d_max * (1 + params.pattern_margin), dims=2)
    n = tissue.n_particles
    own = np.sort(tissue.links, axis=1)
    extra = near[~np.isin(near[:, 0] * n + near[:, 1], own[:, 0] * n + own[:, 1])]
    padded = tissue.copy()
    if len(extra):
        padded.add_links(extra, k1=0.0, k2=0.0, k3=0.0, f_star=1.0)
    return padded


def refactor_seconds(tissue: et.Tissue, loads: et.Loads | None, params: PlasticityParams, repeats: int = 7) -> float:
    """Median time of one CHOLMOD numeric refactorisation of the planar Hessian on the run's pattern.

    Parameters
    ----------
    tissue : Tissue
        The state whose Hessian is factorised.
    loads : Loads or None
        The run's loads.
    params : PlasticityParams
        ``d_max`` and ``pattern_margin`` of the run's pattern.
    repeats : int
        Refactorisations timed.

    Returns
    -------
    float
        Seconds.
    """
    K, _ = et.stiffness_matrix(with_pattern_links(tissue, params), loads)
    K = sp.tril(K).tocsc()
    shift = 1e-8 * float(np.abs(K.diagonal()).mean())
    from sksparse import cholmod  # after equitissue, which loads it with one-thread OpenMP teams

    factor = cholmod.analyze(K, mode="supernodal")
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        factor.cholesky_inplace(K, beta=shift)
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def one_run(name: str, n: int, tissue: et.Tissue, loads: et.Loads | None, events: int, seed: int,
            tol: float | None = None) -> dict:
    """One timed run: throughput, cost per event and its phases in refactorisation-equivalents.

    Parameters
    ----------
    name : str
        The scene (recorded only).
    n : int
        Cells (recorded only).
    tissue, loads :
        The scene (:func:`scene`).
    events : int
        Link events of the run.
    seed : int
        The run's seed.
    tol : float, optional
        The equilibrium tolerance of every event (``PlasticityParams.tol``; default its default).

    Returns
    -------
    dict
        One row of ``runs.csv``.
    """
    params = PlasticityParams() if tol is None else PlasticityParams(tol=tol)
    load0 = os.getloadavg()
    with pinned_blas_threads(1):
        ref0 = refactor_seconds(tissue, loads, params)
    run = Plasticity(params).run(tissue, loads, events=events, seed=seed, progress=False,
                                 observe=Observers(interval=1.0, positions=False))
    with pinned_blas_threads(1):
        ref = 0.5 * (ref0 + refactor_seconds(run.tissue, loads, params))
    load1 = os.getloadavg()
    wall, k = run.stats["wall_time"], max(run.n_events, 1)
    ev = run.events
    row = dict(scene=name, n=n, seed=seed, tol=params.tol, events=run.n_events, steps=run.n_steps, simulated_s=run.time,
               wall_s=wall, events_per_s=run.n_events / wall, simulated_per_wall=run.time / wall,
               refactor_ms=1e3 * ref, event_ms=1e3 * wall / k, cost=wall / k / ref,
               factorizations_per_event=float(ev["factorizations"].sum()) / k,
               iterations_per_event=float(ev["iterations"].sum()) / k,
               pattern_rebuilds=run.stats["pattern_rebuilds"], fallbacks=int((ev["substeps"] > 0).sum()),
               load_before=" ".join(f"{x:.2f}" for x in load0), load_after=" ".join(f"{x:.2f}" for x in load1))
    per_step = run.stats["phase_wall_per_step"]
    for phase in PHASES:
        row[f"cost_{phase}"] = per_step.get(phase, 0.0) * run.n_steps / k / ref
    return row


def summary(rows: list[dict]) -> list[dict]:
    """Min, median and max over the runs of each scene and size.

    Parameters
    ----------
    rows : list of dict
        Rows of :func:`one_run`.

    Returns
    -------
    list of dict
        One row per (scene, n): ``<key>_min``, ``<key>_median``, ``<key>_max`` of every number.
    """
    out = []
    for key in dict.fromkeys((r["scene"], r["n"]) for r in rows):
        group = [r for r in rows if (r["scene"], r["n"]) == key]
        row = dict(scene=key[0], n=key[1], runs=len(group),
                   load=f"{group[0]['load_before']} .. {group[-1]['load_after']}")
        for field, value in group[0].items():
            if field in ("scene", "n", "seed") or not isinstance(value, int | float):
                continue
            values = np.array([g[field] for g in group], dtype=float)
            row.update({f"{field}_min": float(values.min()), f"{field}_median": float(np.median(values)),
                        f"{field}_max": float(values.max())})
        out.append(row)
    return out


def _mmm(row: dict, field: str, fmt: str = ".3g") -> str:
    return "-".join(format(row[f"{field}_{s}"], fmt) for s in ("min", "median", "max"))


def markdown(rows: list[dict]) -> str:
    """The summary as the two Markdown tables of ``studies/BENCHMARKS.md`` (throughput, phases).

    Parameters
    ----------
    rows : list of dict
        Rows of :func:`summary`.

    Returns
    -------
    str
        Markdown.
    """
    head = ("| scene | N | runs x events | events / wall s | simulated s / wall s | event (ms) | "
            "refactorisation (ms) | cost (refactorisation-equivalents) | factorisations / event | load avg |\n"
            "|---|---|---|---|---|---|---|---|---|---|\n")
    lines = [head]
    for r in rows:
        lines.append(f"| {r['scene']} | {r['n']} | {r['runs']} x {r['events_median']:.0f} | {_mmm(r, 'events_per_s')} "
                     f"| {_mmm(r, 'simulated_per_wall')} | {_mmm(r, 'event_ms')} | {_mmm(r, 'refactor_ms')} | "
                     f"**{_mmm(r, 'cost')}** | {_mmm(r, 'factorizations_per_event', '.2f')} | {r['load']} |\n")
    groups = {"rates": ("removal_rates", "insertion_rates"), "candidates": ("candidates",),
              "kernels": ("newton_kernels",), "assembly": ("newton_assembly",),
              "factorisation": ("newton_factorization",), "solve": ("newton_solve", "newton_projection"),
              "line search": ("newton_line_search",),
              "solver set-up, check": ("newton_setup", "newton_other", "newton_stability"),
              "gauge": ("gauge",), "bookkeeping": ("bookkeeping",)}
    lines.append("\n| scene | N | " + " | ".join(groups) + " |\n|---|---|" + "---|" * len(groups) + "\n")
    for r in rows:
        cells = [f"{sum(r[f'cost_{p}_median'] for p in parts):.3f}" for parts in groups.values()]
        lines.append(f"| {r['scene']} | {r['n']} | " + " | ".join(cells) + " |\n")
    return "".join(lines)


def run(quick: bool = False, out: Path | None = None, *, sizes: tuple[int, ...] | None = None,
        scenes: tuple[str, ...] = SCENES, runs: int = 3, events: dict | None = None, quiet: bool = False,
        tol: float | None = None) -> dict:
    """Run the benchmark and write its tables.

    Parameters
    ----------
    quick : bool
        N = 300, 40 events, 3 runs per scene, into ``results/quick/bench_plasticity``.
    out : Path, optional
        Output folder (default :func:`common.output_dir`).
    sizes : tuple of int, optional
        Sheet sizes (default 1100, 1e4, 1e5).
    scenes : tuple of str
        Among :data:`SCENES`.
    runs : int
        Runs per scene and size (seeds 1..runs), >= 1.
    events : dict, optional
        Events per run by size (default :data:`EVENTS`; sizes not in it: 60).
    quiet : bool
        Print nothing.
    tol : float, optional
        Equilibrium tolerance of the plastic runs (default ``PlasticityParams``'s, 1e-9 F0).

    Returns
    -------
    dict
        ``rows`` (summary), ``runs`` (per run), ``out``, ``files``, ``wall_time``.

    Raises
    ------
    ValueError
        ``runs < 1`` or an unknown scene.
    """
    t0 = time.perf_counter()
    if runs < 1:
        raise ValueError(f"runs must be >= 1, got {runs}")
    if quick:
        sizes, events, runs = QUICK["sizes"], QUICK["events"], QUICK["runs"]
    sizes = tuple(EVENTS) if sizes is None else sizes
    events = EVENTS if events is None else events
    out = common.output_dir(NAME, quick, out)
    rows = []
    for name in scenes:
        for n in sizes:
            with pinned_blas_threads(1):
                tissue, loads = scene(name, n)
            for seed in range(1, runs + 1):
                rows.append(one_run(name, n, tissue, loads, events.get(n, 60), seed, tol))
                if not quiet:
                    print(json.dumps({k: (float(f"{v:.4g}") if isinstance(v, float) else v)
                                      for k, v in rows[-1].items()}), flush=True)
    table = summary(rows)
    files = [out / "runs.csv", out / "summary.csv", out / "summary.md"]
    et.sweep.to_csv(rows, files[0])
    et.sweep.to_csv(table, files[1])
    files[2].write_text(markdown(table))
    if not quiet:
        print(markdown(table))
    return dict(rows=table, runs=rows, out=out, files=files, wall_time=time.perf_counter() - t0)


#: Where one event's time goes, finer than the engine's phases (``--profile``): label -> the
#: functions (``file:function`` as :mod:`cProfile` names them) whose cumulative time it is.
PROFILE_PARTS = {
    "zero-mode pins (set-up)": ("solvers/dofs.py:zero_mode_pins",),
    "layout, solver lookup (set-up)": ("solvers/workspace.py:prepare",),
    "kept-factor chord: changed links, Woodbury columns": ("solvers/factor_memory.py:chord",),
    "  of which Woodbury columns (one solve per new link)": ("solvers/factor_memory.py:_link_columns",),
    "free-sheet regauging: components, rigid modes": ("plasticity/regauge.py:_groups",),
    "chord steps (solve, trial state, residual)": ("solvers/chord.py:chord_step",),
    "  of which the kept factor's solve with its Woodbury correction": ("solvers/factor_memory.py:solve",),
    "  of which the free-sheet regauged solve (the line above included)": ("plasticity/regauge.py:solve",),
    "  of which trial state: kernels, gradient, Pi": ("solvers/problem.py:trial",),
    "Newton steps with a new factorisation": ("solvers/newton.py:newton_iteration",),
    "residual check, paper-form forces": ("solvers/result.py:measured",),
    "result (check included)": ("solvers/result.py:equilibrium",),
    "rigid-motion gauge (commit)": ("solvers/gauge.py:remove_rigid_motion",),
    "all triangular solves (CHOLMOD)": ("solvers/linsolve.py:solve",),
    "rates (removal, insertion; candidates included)": ("plasticity/link_events.py:rates",),
    "  of which insertion candidates": ("plasticity/link_events.py:candidates",),
    "whole re-equilibration": ("plasticity/reequilibrate.py:relax",),
    "whole step": ("plasticity/engine.py:step",),
}


def profile(name: str, n: int, events: int, seed: int = 1) -> list[tuple[str, float, float]]:
    """One run under :mod:`cProfile`: the cumulative time per event of :data:`PROFILE_PARTS`.

    cProfile adds a fixed cost to every Python call, so the parts made of many small calls read
    high; the whole step is given in the same units for comparison.

    Parameters
    ----------
    name : str
        The scene (:data:`SCENES`).
    n : int
        Cells.
    events : int
        Link events of the run.
    seed : int
        The run's seed.

    Returns
    -------
    list of (label, ms per event, refactorisation-equivalents per event)
        The unit is :func:`refactor_seconds` of the start, timed without the profiler.
    """
    import cProfile
    import pstats

    params = PlasticityParams()
    with pinned_blas_threads(1):
        tissue, loads = scene(name, n)
        ref = refactor_seconds(tissue, loads, params)
        prof = cProfile.Profile()
        prof.enable()
        run = Plasticity(params).run(tissue, loads, events=events, seed=seed, progress=False,
                                     observe=Observers(interval=1.0, positions=False))
        prof.disable()
    stats = pstats.Stats(prof).stats  # (file, line, function) -> (calls, primitive, tottime, cumtime, callers)
    k = max(run.n_events, 1)
    out = []
    for label, names in PROFILE_PARTS.items():
        seconds = 0.0
        for key, value in stats.items():
            where = f"{Path(key[0]).parent.name}/{Path(key[0]).name}:{key[2]}"
            if where in names:
                seconds += value[3]
        out.append((label, 1e3 * seconds / k, seconds / k / ref))
    out.append(("one refactorisation (unit, ms)", 1e3 * ref, 1.0))
    return out


def trajectory_hash(pinned: bool) -> str:
    """Hash of a short run's trajectory (40 events, N = 3000, ``fig5``), BLAS pinned to 1 thread or not."""
    with pinned_blas_threads(1):
        tissue, loads = scene("fig5", 3000)
    result = Plasticity().run(tissue, loads, events=40, seed=1, observe=Observers(interval=0.5),
                              blas_threads=1 if pinned else None)
    return hashlib.sha256(result.samples["positions"].tobytes() + result.tissue.positions.tobytes()).hexdigest()[:16]


def threads_check() -> None:
    """Print :func:`trajectory_hash` from fresh processes with 1 and 2 OpenBLAS threads, pinned or not."""
    for pinned in (False, True):
        for threads in ("1", "2"):
            env = {**os.environ, "OPENBLAS_NUM_THREADS": threads}
            code = f"import bench_plasticity as b; print(b.trajectory_hash({pinned}))"
            res = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True,
                                 cwd=Path(__file__).resolve().parent)
            print(f"OPENBLAS_NUM_THREADS={threads} pinned={pinned}: {res.stdout.strip()}", flush=True)


def main(argv: list[str] | None = None) -> dict | None:
    """Command line (module docstring)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="N = 300, 40 events, 3 runs (seconds)")
    ap.add_argument("--threads", action="store_true", help="BLAS threads against bit-reproducibility")
    ap.add_argument("--sizes", default=None, help="comma-separated sheet sizes (default 1100,10000,100000)")
    ap.add_argument("--scenes", default=",".join(SCENES), help="comma-separated, among fig5,fig8")
    ap.add_argument("--runs", type=positive_int, default=3, help="runs per scene and size (seeds 1..runs)")
    ap.add_argument("--out", type=Path, default=None, help="output folder")
    ap.add_argument("--tol", type=positive_finite, default=None,
                    help="equilibrium tolerance of every event (default 1e-9)")
    ap.add_argument("--profile", default=None, metavar="SCENE:N:EVENTS",
                    help="one run under cProfile: where an event's time goes (e.g. fig8:1100:200)")
    args = ap.parse_args(argv)
    if args.profile:
        name, n, events = args.profile.split(":")
        print(f"| {name}, N = {n}, {events} events | ms / event | refactorisation-equivalents |\n|---|---|---|")
        for label, ms, eq in profile(name, int(float(n)), int(events)):
            print(f"| {label} | {ms:.2f} | {eq:.3f} |")
        return None
    if args.threads:
        threads_check()
        return None
    sizes = None if args.sizes is None else tuple(int(float(s)) for s in args.sizes.split(","))
    return run(args.quick, args.out, sizes=sizes, scenes=tuple(args.scenes.split(",")), runs=args.runs,
               tol=args.tol)


if __name__ == "__main__":
    main()
