"""Scaling of the Newton solve with the number of cells.

Planar sheet of scene (a) (``random_sheet(n, k1 = k2 = 0.01)``, uniaxial F0)
for N = 1e3, 3e3, 1e4, 3e4, 1e5, both the planar 3N solve and the full 6N
solve (``planar=False``), and N = 1e6 planar with the backend ``auto`` picks
(AMG beyond 2e6 unknowns) to tol 1e-8. Each size runs in its own process so
its peak resident memory is its own. Per run: time to equilibrium, Newton
iterations, peak RSS, the split between phases, and one CHOLMOD numeric
refactorisation of the final matrix (Newton's total in refactorisation
equivalents). Sizes up to 2e5 are solved twice in the same process: the
first solve pays the first touch of the factor's memory (page faults, slow
on a virtual machine), the second (from scratch, fresh workspace) does not.
Fits the exponent of time against N (first solves).

Run: ``.venv/bin/python studies/bench_scaling.py [--sizes 1e3,3e3,...] [--million]``
Writes ``results/scaling.csv``.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np


def child(n: int, planar: bool, tol: float, solver: str) -> None:
    import resource

    import equitissue as et

    warm = et.random_sheet(200, seed=1)  # first-call imports and caches, not timed
    et.equilibrate(warm, et.scenes.uniaxial(warm, 1.0), planar=None if planar else False, linear_solver=solver)
    t0 = time.perf_counter()
    sheet = et.random_sheet(n, seed=0, k1=0.01, k2=0.01)
    loads = et.scenes.uniaxial(sheet, et.force_unit(sheet))
    build = time.perf_counter() - t0
    r = et.equilibrate(sheet, loads, tol=tol, planar=None if planar else False, linear_solver=solver)
    again = None  # the same solve again, from scratch, with the process's allocator warm
    if n <= 200_000:
        again = et.equilibrate(sheet, loads, tol=tol, planar=None if planar else False, linear_solver=solver)
    refactor = None
    if r.linear_solver == "cholmod":
        import scipy.sparse as sp
        from sksparse.cholmod import analyze

        K, _ = et.stiffness_matrix(r.tissue, loads, planar=None if planar else False)
        lower = sp.tril(K, format="csc")
        beta = 1e-8 * float(np.abs(K.diagonal()).mean())  # free sample: shift off the rigid modes
        f = analyze(lower, mode="supernodal")
        times = []
        for _ in range(3):
            s = time.perf_counter()
            f.cholesky_inplace(lower, beta=beta)
            times.append(time.perf_counter() - s)
        refactor = min(times)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20
    print(json.dumps(dict(n=n, planar=r.planar, dofs=r.dofs, solver=r.linear_solver, converged=r.converged,
                          reason=r.reason.name, iterations=r.iterations, residual=r.residual, wall_s=r.wall_time,
                          wall_again_s=None if again is None else again.wall_time,
                          factorizations=r.stats.get("factorizations"), chord_steps=r.stats.get("chord_steps"),
                          build_s=build, refactor_s=refactor, peak_gib=peak, **{f"t_{k}": v for k, v in
                                                                              r.timings.items()})))


def run(n: int, planar: bool, tol: float, solver: str) -> dict:
    out = subprocess.run([sys.executable, __file__, "--child", str(n), str(int(planar)), str(tol), solver],
                         capture_output=True, text=True)
    if out.returncode != 0:
        return dict(n=n, planar=planar, converged=False, reason=f"process failed: {out.stderr.strip()[-200:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--sizes", default="1e3,3e3,1e4,3e4,1e5")
    parser.add_argument("--million", action="store_true", help="also N = 1e6 planar to tol 1e-8")
    parser.add_argument("--out", type=Path, default=Path("results"))
    parser.add_argument("--child", nargs=4, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        n, planar, tol, solver = args.child
        child(int(float(n)), bool(int(planar)), float(tol), solver)
        return
    from equitissue.io.progress import progress

    rows = []
    sizes = [int(float(s)) for s in args.sizes.split(",")]
    bar = progress(2 * len(sizes) + args.million, "scaling", unit="run")
    for planar in (True, False):
        for n in sizes:
            bar.set_postfix_str(f"N = {n}, {'planar' if planar else '6N'}")
            row = run(n, planar, 1e-10, "auto")
            rows.append(row)
            bar.update()
            report(row)
        fit(rows, planar)
    if args.million:
        bar.set_postfix_str("N = 1e6, planar")
        row = run(1_000_000, True, 1e-8, "auto")
        rows.append(row)
        bar.update()
        report(row)
    bar.close()
    from equitissue.sweep import to_csv  # the parent imports the library only here: children are measured

    to_csv(rows, args.out / "scaling.csv")
    print(f"wrote {args.out / 'scaling.csv'}")


def report(r: dict) -> None:
    if "wall_s" not in r:
        print(f"N={r['n']} planar={r['planar']}: {r['reason']}")
        return
    eq = ""
    if r.get("refactor_s"):
        eq = f", {r['wall_s'] / r['refactor_s']:.1f} refactorisations"
        if r.get("wall_again_s"):
            eq += f" (again, warm allocator: {r['wall_again_s']:.2f} s = {r['wall_again_s'] / r['refactor_s']:.1f})"
    phases = ", ".join(f"{k[2:]} {v:.2f}" for k, v in r.items() if k.startswith("t_"))
    print(f"N={r['n']:>8} {'3N' if r['planar'] else '6N'} ({r['dofs']} unknowns, {r['solver']}): "
          f"{'converged' if r['converged'] else 'NOT converged (' + r['reason'] + ')'} in {r['iterations']} "
          f"iterations ({r.get('factorizations')} factorisations), {r['wall_s']:.2f} s{eq}, "
          f"peak {r['peak_gib']:.2f} GiB; phases (s): {phases}")


def fit(rows: list[dict], planar: bool) -> None:
    pts = [(r["n"], r["wall_s"]) for r in rows if r.get("planar") == planar and r.get("converged")]
    if len(pts) >= 2:
        x, y = np.log(np.array(pts, dtype=float)).T
        slope = np.polyfit(x, y, 1)[0]
        print(f"{'3N' if planar else '6N'}: time ~ N^{slope:.2f} (goal <= 1.3)")


if __name__ == "__main__":
    main()
