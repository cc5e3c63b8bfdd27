"""Newton benchmarks (issues: core kernels, Newton solver). Prints the figures.

Three measurements, each side by side in one run:

``kernels``  energy + gradient + Hessian kernels for every link of a 1e4-particle
             sheet against one CHOLMOD numeric refactorisation of the assembled
             6N matrix (goal: kernels <= 0.5 refactorisation).
``newton``   1100-particle planar sheet, k1 = k2 = 0.01 k3, uniaxial total force F0:
             Newton to tol 1e-10 against one CHOLMOD refactorisation of its own
             (planar, 3N) matrix (goal <= 8x), and against RK4 to tol 1e-6 on the
             same scene (goal: Newton >= 1000x faster).
``large``    1e5-particle sheet, full 6N solve (planar=False): time, iterations,
             peak resident memory (goal < 8 GB), in a subprocess.

``quick``    (the default, about half a minute) ``kernels`` at 2000 particles and
             ``newton`` with RK4 cut at 10 s (its speed-up then a lower bound).

Run: ``.venv/bin/python studies/bench_newton.py [quick|kernels|newton|large|all] [--rk4-budget S]``.
The full benchmark (RK4 run to 1e-6: about 15-30 minutes; and the 1e5 run):
``studies/bench_newton.py all --rk4-budget 1800`` (``equitissue bench newton all --rk4-budget 1800``).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time

import numpy as np

import equitissue as et
from equitissue.io.arguments import non_negative, positive_int
from equitissue.io.progress import progress
from equitissue.mechanics import kernels


def best_of(fn, repeat: int = 7) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def refactor_time(K, repeat: int = 9) -> float:
    """Min wall time of one CHOLMOD numeric refactorisation (symbolic analysis reused).

    A free sample's matrix has rigid-body zero modes (Newton pins a few
    unknowns instead); here it is shifted by 1e-8 x its mean diagonal, which
    leaves the numeric work unchanged.
    """
    import scipy.sparse as sp
    from sksparse.cholmod import analyze

    lower = sp.tril(K, format="csc")
    beta = 1e-8 * float(np.abs(K.diagonal()).mean())
    factor = analyze(lower, mode="supernodal")
    factor.cholesky_inplace(lower, beta=beta)
    return best_of(lambda: factor.cholesky_inplace(lower, beta=beta), repeat)


def shape_difference(P, Q) -> float:
    """Max position difference after the best rigid alignment of Q onto P (Kabsch)."""
    p, q = P - P.mean(0), Q - Q.mean(0)
    U, _, Vt = np.linalg.svd(q.T @ p)
    D = np.diag([1, 1, np.sign(np.linalg.det(U @ Vt))])
    return float(np.abs(q @ (U @ D @ Vt) - p).max())


def loaded_sheet(n: int, seed: int = 0):
    sheet = et.random_sheet(n, seed=seed, k1=0.01, k2=0.01, k3=1.0)
    return sheet, et.scenes.uniaxial(sheet, et.force_unit(sheet))


def bench_kernels(n: int = 10_000) -> dict:
    sheet, loads = loaded_sheet(n)
    state = et.equilibrate(sheet, loads, planar=False).tissue  # a stressed, generic state
    d, tA, tB, nA, nB = state.link_vectors()

    def all_kernels():
        kernels.spatial.bend_egh(d, tA, tB, state.k1)
        kernels.spatial.twist_egh(nA, nB, state.k2)
        kernels.spatial.stretch_egh(d, state.rest_length, state.k3)

    t_kernels = best_of(all_kernels)
    t_vectors = best_of(state.link_vectors)
    K, _ = et.stiffness_matrix(state, loads, planar=False)
    t_refactor = refactor_time(K)
    out = dict(n=n, links=state.n_links, unknowns=K.shape[0], kernels_s=t_kernels, lab_vectors_s=t_vectors,
               refactor_s=t_refactor, ratio=(t_kernels + t_vectors) / t_refactor)
    print(f"[kernels] N={n} L={state.n_links} 6N={K.shape[0]}: kernels (bend+twist+stretch, E/g/H) "
          f"{t_kernels * 1e3:.1f} ms + lab-frame vectors {t_vectors * 1e3:.1f} ms; one CHOLMOD refactorisation "
          f"{t_refactor * 1e3:.1f} ms; ratio {out['ratio']:.2f} (goal <= 0.5)")
    return out


def bench_newton(n: int = 1100, rk4_budget: float = 1800.0) -> dict:
    sheet, loads = loaded_sheet(n)
    et.equilibrate(sheet, loads)  # warm-up (imports, caches)
    runs = [et.equilibrate(sheet, loads, tol=1e-10) for _ in range(5)]
    best = min(runs, key=lambda r: r.wall_time)
    assert best.converged, best.message
    K, _ = et.stiffness_matrix(best.tissue, loads)
    t_refactor = refactor_time(K)
    ratio = best.wall_time / t_refactor
    print(f"[newton] N={n} planar={best.planar} unknowns={best.dofs}: Newton to 1e-10 in {best.iterations} "
          f"iterations, {best.wall_time * 1e3:.1f} ms (best of 5); one CHOLMOD refactorisation of its matrix "
          f"{t_refactor * 1e3:.2f} ms; Newton = {ratio:.1f} refactorisations (goal <= 8)")
    print("         phases: " + ", ".join(f"{k} {v * 1e3:.1f} ms" for k, v in best.timings.items()))
    print(f"         residual history: {' '.join(f'{h:.1e}' for h in best.history)}")
    if rk4_budget <= 0:
        return dict(n=n, newton_s=best.wall_time, iterations=best.iterations, refactor_s=t_refactor, ratio=ratio)
    with progress(None, "RK4 to 1e-6", unit="step") as bar:
        def report(step, res, _):
            bar.update(1)
            if step % 1000 == 0:
                bar.set_postfix_str(f"residual {res:.2e}", refresh=False)
            return False

        rk4 = et.equilibrate(sheet, loads, method="rk4", tol=1e-6, max_steps=10**9, max_time=rk4_budget,
                             record_every=1000, callback=report)
    newton6 = min((et.equilibrate(sheet, loads, tol=1e-6) for _ in range(5)), key=lambda r: r.wall_time)
    speedup = rk4.wall_time / newton6.wall_time
    verdict = "" if rk4.converged else f" (RK4 did NOT reach 1e-6 within {rk4_budget:.0f} s: speed-up is a lower bound)"
    print(f"[newton] RK4 (dt={rk4.stats['dt']:.3g}) to tol 1e-6: {rk4.iterations} steps, {rk4.wall_time:.1f} s, "
          f"residual {rk4.residual:.2e}; Newton to 1e-6: {newton6.wall_time * 1e3:.1f} ms; "
          f"speed-up {speedup:.0f}x (goal >= 1000x){verdict}")
    dx = shape_difference(best.tissue.positions, rk4.tissue.positions)
    print(f"         max |r_rk4 - r_newton| after rigid alignment (free sample) = {dx:.2e}")
    return dict(n=n, newton_s=best.wall_time, iterations=best.iterations, refactor_s=t_refactor, ratio=ratio,
                rk4_s=rk4.wall_time, rk4_steps=rk4.iterations, rk4_converged=rk4.converged,
                newton_1e6_s=newton6.wall_time, speedup=speedup)


def _large_child(n: int) -> None:
    import resource

    t0 = time.perf_counter()
    sheet, loads = loaded_sheet(n)
    t_build = time.perf_counter() - t0
    r = et.equilibrate(sheet, loads, tol=1e-10, planar=False)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20  # GiB (ru_maxrss is KiB on Linux)
    print(json.dumps(dict(n=n, build_s=t_build, converged=r.converged, reason=r.reason.name,
                          iterations=r.iterations, residual=r.residual, wall_s=r.wall_time, dofs=r.dofs,
                          solver=r.linear_solver, timings=r.timings, peak_gib=peak)))


def bench_large(n: int = 100_000) -> dict:
    out = subprocess.run([sys.executable, __file__, "_large", "--n", str(n)], capture_output=True, text=True,
                         check=True)
    res = json.loads(out.stdout.strip().splitlines()[-1])
    print(f"[large] N={n} full 6N ({res['dofs']} unknowns, {res['solver']}): converged={res['converged']} "
          f"({res['reason']}) in {res['iterations']} iterations, {res['wall_s']:.1f} s, residual "
          f"{res['residual']:.1e}; peak RSS {res['peak_gib']:.2f} GiB (goal < 8 GB); build {res['build_s']:.1f} s")
    print("        phases: " + ", ".join(f"{k} {v:.2f} s" for k, v in res["timings"].items()))
    return res


#: RK4 wall-time budget (s) of the quick default and of the named measurements.
QUICK_RK4_BUDGET, FULL_RK4_BUDGET = 10.0, 1800.0


def main(argv: list[str] | None = None) -> None:
    """Run the measurements named on the command line (default ``quick``).

    Parameters
    ----------
    argv : list of str, optional
        Arguments (default ``sys.argv[1:]``).
    """
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("what", nargs="?", default="quick",
                        choices=["quick", "kernels", "newton", "large", "all", "_large"],
                        help="which measurement (default quick: about half a minute)")
    parser.add_argument("--n", type=positive_int, default=None, help="number of particles (default per measurement)")
    parser.add_argument("--rk4-budget", type=non_negative, default=None,
                        help=f"wall seconds allowed for RK4 (0: skip RK4; default {QUICK_RK4_BUDGET:g} for quick, "
                             f"{FULL_RK4_BUDGET:g} otherwise)")
    args = parser.parse_args(argv)
    if args.what == "_large":
        _large_child(args.n)
        return
    import os

    quick = args.what == "quick"
    budget = args.rk4_budget if args.rk4_budget is not None else (QUICK_RK4_BUDGET if quick else FULL_RK4_BUDGET)
    blas = os.path.realpath("/usr/lib/x86_64-linux-gnu/libblas.so.3")
    print(f"machine: {os.cpu_count()} cores; CHOLMOD's BLAS (libblas.so.3) -> {blas}")
    if args.what in ("kernels", "all", "quick"):
        bench_kernels(args.n or (2000 if quick else 10_000))
    if args.what in ("newton", "all", "quick"):
        bench_newton(args.n or 1100, budget)
    if args.what in ("large", "all"):
        bench_large(args.n or 100_000)
    if quick:
        print(f"quick benchmark (RK4 cut at {budget:g} s). The full one, RK4 to 1e-6 (15-30 minutes) and a 1e5-cell "
              f"run: equitissue bench newton all --rk4-budget {FULL_RK4_BUDGET:g}")


if __name__ == "__main__":
    main()
