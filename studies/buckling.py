"""Euler buckling of a 3D sheet under displacement-controlled compression, by arclength continuation.

A random sheet (3D, six unknowns per particle) is compressed along x by holding its 10% x-stripes
at prescribed positions (``scenes.stretch`` with strain ``-s``), ends clamped (stripe rotations
locked) or free to rotate (``lock_rotation=False``; the stripes still cannot tilt as a whole, being
held in z over their width). ``et.continuation`` follows the flat branch until it loses stability
(``stable_only``), locating the first bifurcation by bisection; ``Path.branch`` then follows the
buckled branch (+z side of the null mode).

Beam prediction, from the library's own measured moduli of the same sheet: ``EI`` from plate
bending (eq ``flex``, :func:`equitissue.analysis.bending_modulus`, whole width) and the tangent
``E2D`` (:func:`equitissue.analysis.tangent_uniaxial_moduli`, stripe gauge). Euler's load of the
free span ``L`` (between the stripes' inner edges) is ``P_c = pi^2 EI / (K L)^2`` with ``K = 1/2``
for clamped ends and ``K = 1`` for pinned ends; divided by the axial stiffness ``E2D W`` it is the
span's critical strain, and ``s_c = (pi^2 EI / (E2D W (K L)^2)) L / D`` the scene's (``D`` the
distance between the stripes' centroids, over which ``s`` is defined; the stripes do not deform).
The free-rotating case is compared with both factors: its ends are neither pinned nor clamped.

Post-buckling: the amplitude ``A = max |z|`` against ``s - s0`` near threshold (log-log slope,
expected 1/2; ``s0`` from the normal form ``s = s0 + a A^2 + b A^4`` fitted to the branch), and its
coefficient against the inextensible elastica's ``A = (2/pi) L
sqrt(eps_span - eps_c)`` (both for the clamped ``(1 - cos)`` and the pinned ``sin`` mode). Mode
shape: the number of half-waves of the null mode's mean z-profile along x (bins of one cell size
over the free span; extrema above 10% of the largest).

Run: ``python studies/buckling.py [--quick] [--workers N] [--out DIR]``; the cost benchmark
(``studies/BENCHMARKS.md``): ``python studies/buckling.py --bench [--runs 3]``; where a smooth
point's time goes: ``python studies/buckling.py --profile 1`` (or ``3``: ``inertia_every``).
Writes ``results/buckling/`` (``--quick``: ``results/quick/buckling/``): ``runs.jsonl``,
``runs.csv``, ``summary.csv`` (by N, k1, k2, ends), ``buckling.png`` and ``path_<case>.npz`` (the
first seed's paths); prints a table.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import numpy as np

import equitissue as et
from equitissue.analysis import bending_modulus, tangent_uniaxial_moduli
from equitissue.io.arguments import non_negative_int, positive_int

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_newton  # noqa: E402
import common  # noqa: E402

NAME = "buckling"
VALUES = ("s_c", "s_pred_clamped", "s_pred_pinned", "ratio_clamped", "ratio_pinned", "amp_exponent",
          "amp_coefficient_ratio", "s0_minus_s_c", "half_waves", "branch_stable", "EI", "E2D", "points",
          "factorizations", "wall_time")
FRACTION = 0.1


def geometry(sheet) -> dict:
    """Free span ``L`` (inner edges of the stripes), stripe centroid distance ``D``, width ``W``."""
    low, high = et.scenes.stripes(sheet, "x", FRACTION)
    x, y = sheet.positions[:, 0], sheet.positions[:, 1]
    return dict(L=float(x[high].min() - x[low].max()), D=float(x[high].mean() - x[low].mean()),
                W=float(y.max() - y.min()), low=low, high=high)


def predictions(EI: float, E2D: float, geo: dict) -> dict:
    """Euler's critical strain of the scene for clamped (K = 1/2) and pinned (K = 1) ends."""
    eps = {K: np.pi**2 * EI / (E2D * geo["W"] * (K * geo["L"]) ** 2) for K in (0.5, 1.0)}
    return dict(s_pred_clamped=eps[0.5] * geo["L"] / geo["D"], s_pred_pinned=eps[1.0] * geo["L"] / geo["D"])


def half_waves(sheet, z: np.ndarray, geo: dict) -> int:
    """Half-waves of the mean z-profile over the free span (extrema above 10% of the largest |z|)."""
    x = sheet.positions[:, 0]
    lo, hi = float(x[geo["low"]].max()), float(x[geo["high"]].min())
    edges = np.linspace(lo, hi, max(int(round(hi - lo)), 3) + 1)
    which = np.digitize(x, edges) - 1
    prof = np.array([z[which == k].mean() for k in range(len(edges) - 1) if np.any(which == k)])
    prof = np.concatenate([[0.0], prof, [0.0]])  # held stripes at z = 0
    big = np.abs(prof) > 0.1 * np.abs(prof).max()
    signs = np.sign(np.diff(prof))
    turns = [k for k in range(1, len(signs)) if signs[k] != signs[k - 1] and big[k]]
    return len(turns)


def amplitude_fit(branch, s_c: float, geo: dict) -> dict:
    """Post-buckling amplitude ``A = max |z|`` on the branch against the parameter.

    The pitchfork's normal form ``s = s0 + a A^2 + b A^4`` is fitted (least squares) to the
    branch points; the log-log slope of ``A`` against ``s - s0`` (expected 1/2) then does not
    depend on the located ``s_c``, whose error (~1e-7) would dominate ``s - s_c`` at the first
    branch points. The coefficient is the median of ``A`` over the elastica's
    ``(2/pi) L sqrt((s - s0) D / L)`` (the free span's extra compression).
    """
    s = branch.parameter[1:]
    A = np.array([np.abs(t.positions[:, 2]).max() for t in branch.states[1:]])
    if len(A) < 4:
        return dict(amp_exponent=np.nan, amp_coefficient_ratio=np.nan, s0_minus_s_c=np.nan)
    (s0, _, _), *_ = np.linalg.lstsq(np.column_stack([np.ones_like(A), A**2, A**4]), s, rcond=None)
    ds = s - s0
    keep = (ds > 0) & (A > 0)
    if keep.sum() < 3:
        return dict(amp_exponent=np.nan, amp_coefficient_ratio=np.nan, s0_minus_s_c=float(s0 - s_c))
    slope, _ = np.polyfit(np.log(ds[keep]), np.log(A[keep]), 1)
    elastica = 2.0 / np.pi * geo["L"] * np.sqrt(ds[keep] * geo["D"] / geo["L"])
    return dict(amp_exponent=float(slope), amp_coefficient_ratio=float(np.median(A[keep] / elastica)),
                s0_minus_s_c=float(s0 - s_c))


def _first_unstable(branch) -> float:
    """Parameter of the first unstable point of a branch after its start (NaN: stable throughout)."""
    bad = np.flatnonzero(~branch.stable[1:])
    return float(branch.parameter[1 + bad[0]]) if len(bad) else float("nan")


def task(n: int, seed: int, k1: float, k2: float, clamped: bool, save: str | None = None) -> dict:
    """One sheet and one end condition: moduli, critical strain by continuation, the buckled branch."""
    t0 = time.perf_counter()
    sheet = et.random_sheet(n, seed=seed, k1=k1, k2=k2, k3=1.0)
    geo = geometry(sheet)
    EI = bending_modulus(sheet, fraction=FRACTION)["EI"]
    E2D = tangent_uniaxial_moduli(sheet, fraction=FRACTION)["E2D"]
    pred = predictions(EI, E2D, geo)
    guess = pred["s_pred_clamped"] if clamped else pred["s_pred_pinned"]
    loads_at = lambda s: et.scenes.stretch(sheet, -s, FRACTION, lock_rotation=clamped)  # noqa: E731
    path = et.continuation(sheet, loads_at, 0.0, 4.0 * guess, step=guess / 8, stable_only=True, planar=False,
                           progress=False)
    if not len(path.bifurcations):
        return dict(pred, EI=EI, E2D=E2D, s_c=np.nan, message=path.message, wall_time=time.perf_counter() - t0)
    i = int(path.bifurcations[0])
    s_c = float(path.parameter[i])
    (branch,) = path.branch(i, directions=(1,), max_points=12, stable_only=False)
    mode = branch.states[1].positions[:, 2]
    out = dict(pred, EI=EI, E2D=E2D, s_c=s_c, ratio_clamped=s_c / pred["s_pred_clamped"],
               ratio_pinned=s_c / pred["s_pred_pinned"], half_waves=half_waves(sheet, mode, geo),
               branch_stable=bool(branch.stable[1:].all()), branch_first_unstable=_first_unstable(branch),
               points=len(path) + len(branch),
               factorizations=int(path.factorizations.sum() + branch.factorizations.sum()),
               L=geo["L"], D=geo["D"], W=geo["W"], **amplitude_fit(branch, s_c, geo),
               wall_time=time.perf_counter() - t0)
    if save:
        path.save(Path(save) / f"path_{'clamped' if clamped else 'free'}_n{n}_k1{k1:g}_k2{k2:g}.npz")
        branch.save(Path(save) / f"branch_{'clamped' if clamped else 'free'}_n{n}_k1{k1:g}_k2{k2:g}.npz")
    return out


def grid(quick: bool, out: Path) -> list[dict]:
    if quick:
        cases, seeds = [(100, 0.01, 0.01)], range(2)
    else:  # N = 100 and 400 at k1 = k2 = 0.01: how the ratio to Euler moves with the span
        cases, seeds = [(100, 0.01, 0.01), (400, 0.01, 0.01), (400, 0.1, 0.1), (400, 0.01, 1.0)], range(5)
    return [dict(n=n, seed=s, k1=k1, k2=k2, clamped=c, save=str(out) if s == 0 else None)
            for n, k1, k2 in cases for c in (True, False) for s in seeds]


def figure(records: list[dict], out: Path):
    """a: critical strain measured against predicted; b: a path and its buckled branch (first clamped run)."""
    plt = common.pyplot()
    fig, (a, b) = plt.subplots(1, 2, figsize=(12, 4.8))
    for clamped, marker in ((True, "o"), (False, "s")):
        sel = [r for r in records if r["params"]["clamped"] == clamped and np.isfinite(r["result"]["s_c"])]
        key = "s_pred_clamped" if clamped else "s_pred_pinned"
        a.plot([r["result"][key] for r in sel], [r["result"]["s_c"] for r in sel], marker, mfc="none",
               label=f"{'clamped' if clamped else 'free rotation'} vs Euler K = {'1/2' if clamped else '1'}")
    a.set_xscale("log")
    a.set_yscale("log")
    lim = a.get_xlim()
    a.plot(lim, lim, "k:", lw=1, label="equality")
    a.set_xlabel("Euler prediction from measured EI, E2D (strain)")
    a.set_ylabel("critical strain by continuation")
    a.legend(fontsize=7)
    a.set_title("a  critical strain, every sheet and seed", fontsize=9)
    first = sorted(out.glob("path_clamped_*.npz"), key=lambda f: ("_n400_k10.01_k20.01" not in f.name, f.name))
    if first:
        path = et.Path.load(first[0])
        branch = et.Path.load(first[0].with_name(first[0].name.replace("path_", "branch_")))
        for p in (path, branch):  # plot.path with the amplitude as the measure
            p.measure = np.array([np.abs(t.positions[:, 2]).max() for t in p.states])
            et.plot.path(p, ax=b, ylabel="max |z| (cell sizes)")
    b.set_xlabel("compressive strain s")
    b.set_title(f"b  {first[0].stem.replace('path_', '') if first else ''}: flat, bifurcation, buckled", fontsize=9)
    fig.tight_layout()
    return fig


def run(quick: bool = False, out: Path | None = None, *, scheduler=None, workers: int | None = None,
        quiet: bool = False) -> dict:
    """Run the study (:mod:`common` outputs).

    Parameters
    ----------
    quick : bool
        Two N = 100 sheets, k1 = k2 = 0.01, both end conditions (seconds).
    out : Path, optional
        Output folder (default ``results/buckling/``, quick ``results/quick/buckling/``).
    scheduler, workers, quiet
        Sweep options (:func:`equitissue.sweep.run_sweep`).

    Returns
    -------
    dict
        ``records``, ``rows`` (summary by N, k1, k2, ends), ``out``, ``png``, ``files``, ``wall_time``.
    """
    study = common.Study(NAME, quick, out)
    records = study.sweep(task, grid(quick, study.out), scheduler=scheduler, workers=workers, quiet=quiet)
    rows = study.summary(records, ("n", "k1", "k2", "clamped"), VALUES)
    study.files.extend(sorted(study.out.glob("*.npz")))
    study.figure(figure(records, study.out))
    return study.result(records=records, rows=rows)


def table(rows: list[dict]) -> str:
    lines = [f"{'N':>4} {'k1':>6} {'k2':>6} {'ends':>8} {'s_c':>20} {'s_c/clamped':>12} {'s_c/pinned':>11} "
             f"{'A exponent':>11} {'A/elastica':>10} {'half-waves':>10}"]
    for r in rows:
        lines.append(f"{r['n']:>4} {r['k1']:>6g} {r['k2']:>6g} {'clamped' if r['clamped'] else 'free':>8} "
                     f"{r['s_c_mean']:>9.3e} +- {r['s_c_std']:<7.1e} {r['ratio_clamped_mean']:>12.3f} "
                     f"{r['ratio_pinned_mean']:>11.3f} {r['amp_exponent_mean']:>11.3f} "
                     f"{r['amp_coefficient_ratio_mean']:>10.3f} {r['half_waves_mean']:>10.2f}")
    return "\n".join(lines)


def ldl_time(K, repeat: int = 5) -> float:
    """Min wall time of one CHOLMOD simplicial LDL' refactorisation (what indefinite points cost)."""
    import scipy.sparse as sp
    from sksparse.cholmod import analyze

    lower = sp.tril(K, format="csc")
    factor = analyze(lower, mode="simplicial")
    factor.cholesky_inplace(lower)
    return bench_newton.best_of(lambda: factor.cholesky_inplace(lower), repeat)


def bench_one(n: int, path_points: int, inertia_every: int) -> dict:
    """One benchmark run on an N-particle sheet (k1 = k2 = 0.01, clamped compression, 6N).

    Smooth part: the flat branch to 0.8 ``s_c`` in 40 initial steps; per point the mean and the
    median wall time (refactorisation-equivalents) and the mean factorisations (with
    ``inertia_every > 1`` points alternate between cheap ones and counted ones: the mean is the cost).
    """
    sheet = et.random_sheet(n, seed=0, k1=0.01, k2=0.01)
    loads_at = lambda s: et.scenes.stretch(sheet, -s, FRACTION)  # noqa: E731
    K, _ = et.stiffness_matrix(sheet, loads_at(0.0), planar=False)
    refactor, ldl = bench_newton.refactor_time(K), ldl_time(K)
    opts = dict(progress=False, inertia_every=inertia_every)
    probe = et.continuation(sheet, loads_at, 0.0, 0.05, step=0.001, stable_only=True, **opts)
    s_c = float(probe.parameter[probe.bifurcations[0]])
    smooth = et.continuation(sheet, loads_at, 0.0, 0.8 * s_c, step=0.8 * s_c / 40, max_points=41, **opts)
    t0 = time.perf_counter()
    located = et.continuation(sheet, loads_at, 0.0, 1.5 * s_c, step=s_c / 10, stable_only=True, **opts)
    located_wall = time.perf_counter() - t0
    i = int(located.bifurcations[0])
    out = dict(n=n, unknowns=K.shape[0], inertia_every=inertia_every, refactor_ms=1e3 * refactor,
               ldl_over_refactor=ldl / refactor, s_c=s_c, smooth_points=len(smooth) - 1,
               smooth_point_refactors=float(np.mean(smooth.seconds[1:])) / refactor,
               smooth_point_refactors_median=float(np.median(smooth.seconds[1:])) / refactor,
               smooth_point_factorizations=float(np.mean(smooth.factorizations[1:])),
               locate_refactors=float(located.seconds[i]) / refactor,
               locate_factorizations=int(located.factorizations[i]), located_path_wall=located_wall)
    if path_points:
        t0 = time.perf_counter()
        long = et.continuation(sheet, loads_at, 0.0, 10.0 * s_c, step=10.0 * s_c / (4 * path_points),
                               max_points=path_points, **opts)  # steps grow at most 4x: max_points ends it
        critical = np.concatenate([long.bifurcations, long.limit_points]).astype(int)
        out.update(long_points=len(long), long_wall=time.perf_counter() - t0, long_critical=len(critical),
                   long_wall_on_critical=float(long.seconds[critical].sum()), long_reached=float(long.parameter[-1]),
                   long_factorizations=int(long.factorizations.sum()), long_message=long.message)
    return out


def bench(runs: int = 3, inertia_every: tuple[int, ...] = (1, 3)) -> list[dict]:
    """Cost per continuation point and per located bifurcation in refactorisation-equivalents
    (one CHOLMOD supernodal numeric refactorisation of the start's 6N matrix,
    ``bench_newton.refactor_time``), ``runs`` runs: min, median, max; and a 400-point path at N = 1100;
    for each ``inertia_every`` (1: a factorisation at every point), the settings interleaved run by
    run so that they see the same machine load."""
    rows = []
    for n, points in ((400, 0), (1100, 400)):
        paired = [[bench_one(n, points, every) for every in inertia_every] for _ in range(runs)]  # interleaved
        for k in range(len(inertia_every)):
            samples = [run[k] for run in paired]
            row = {"n": n, "runs": runs}
            for key, value in samples[0].items():
                if isinstance(value, float) and key not in ("n",):
                    vals = sorted(s[key] for s in samples)
                    row[key] = (vals[0], float(np.median(vals)), vals[-1])
                else:
                    row[key] = value
            rows.append(row)
    return rows


def profile(n: int = 1100, inertia_every: int = 1, top: int = 12) -> None:
    """Where a smooth point's time goes: cProfile of the smooth part of :func:`bench_one`, by function."""
    import cProfile
    import pstats

    sheet = et.random_sheet(n, seed=0, k1=0.01, k2=0.01)
    loads_at = lambda s: et.scenes.stretch(sheet, -s, FRACTION)  # noqa: E731
    probe = et.continuation(sheet, loads_at, 0.0, 0.05, step=0.001, stable_only=True, progress=False)
    s_c = float(probe.parameter[probe.bifurcations[0]])
    prof = cProfile.Profile()
    prof.enable()
    et.continuation(sheet, loads_at, 0.0, 0.8 * s_c, step=0.8 * s_c / 40, max_points=41, progress=False,
                    inertia_every=inertia_every)
    prof.disable()
    pstats.Stats(prof).sort_stats("tottime").print_stats(top)


def main(argv: list[str] | None = None) -> dict:
    """Command line: ``--quick``, ``--out``, ``--scheduler``, ``--workers``, ``--bench``; prints the table."""
    parser = common.parser(__doc__)
    parser.add_argument("--bench", action="store_true", help="the cost benchmark instead of the study")
    parser.add_argument("--runs", type=positive_int, default=3, help="benchmark runs (min, median, max)")
    parser.add_argument("--profile", type=non_negative_int, default=0, metavar="EVERY",
                        help="profile the smooth part at N = 1100 with inertia_every=EVERY instead of the study")
    args = parser.parse_args(argv)
    if args.profile:
        profile(inertia_every=args.profile)
        return {}
    if args.bench:
        print("load average before:", os.getloadavg())
        rows = bench(args.runs)
        for r in rows:
            print(r)
        print("load average after:", os.getloadavg())
        return {"bench": rows}
    res = run(**common.sweep_options(args))
    print(table(res["rows"]))
    common.print_done(res)
    return res


if __name__ == "__main__":
    main()
