"""Work-precision: wall time against error for every method, on the same scenes.

Scenes: (a) planar 1100-particle sheet, k1 = k2 = 0.01 k3, uniaxial F0;
(b) 3D plate bending, ~400 particles, k1 = k2 = 0.01 k3; (c) one plastic
event: from the equilibrium of (a) remove the most loaded link and
re-equilibrate; (d) a stiff case, k1/k3 = 1e-4 on (a).

Methods: Newton with CHOLMOD, AMG-CG and SuperLU; the paper's RK4 at its
stability-limited step; LSODA (``scipy.integrate.LSODA``, what the reference
code's later version used) on the same relaxation ODE; L-BFGS on the energy
(``scipy.optimize.minimize``, what vertex-model libraries use for
quasi-static solves). Newton is run once per tolerance; the time-steppers and
L-BFGS run once per scene and record the first moment their residual falls
below each tolerance (a tolerance not reached within the time budget is
recorded as not reached). Error: max position error against a reference
equilibrium (Newton to 1e-13; after rigid alignment for free samples).

Run: ``.venv/bin/python studies/bench_work_precision.py [--budget S] [--scenes abcd] [--quick]``
Writes ``results/work_precision.csv`` and ``results/work_precision_<scene>.png``;
``--quick`` (small sheets, 2 s per method and scene) writes them into
``results/quick/bench_work_precision/`` instead.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

import equitissue as et
from equitissue.io.arguments import positive_finite
from equitissue.io.progress import progress
from equitissue.mechanics.geometry import expmap, hat

sys.path.insert(0, str(Path(__file__).resolve().parent))
import common  # noqa: E402

NAME = "bench_work_precision"

TOLS = [1e-2, 1e-4, 1e-6, 1e-8, 1e-10, 1e-12]


# ------------------------------------------------------------------ scenes
#: Scene letters (module docstring): a uniaxial sheet, b plate bending, c one plastic event, d the stiff case.
SCENES = "abcd"


def scene(name: str, quick: bool):
    n = 300 if quick else 1100
    if name in "acd":
        k = 1e-4 if name == "d" else 0.01
        sheet = et.random_sheet(n, seed=0, k1=k, k2=k)
        loads = et.scenes.uniaxial(sheet, et.force_unit(sheet))
        if name == "c":
            eq = et.equilibrate(sheet, loads, tol=1e-13, raise_on_failure=True).tissue
            F_A, _, _ = et.link_forces(eq)
            eq.remove_links([int(np.argmax(np.linalg.norm(F_A, axis=1)))])
            return eq, loads, True
        return sheet, loads, True
    sheet = et.random_sheet(120 if quick else 400, seed=0, k1=0.01, k2=0.01)
    return sheet, et.scenes.plate_bending(sheet, 0.01 * et.force_unit(sheet)), False


def error(P, ref, free: bool) -> float:
    if not free:
        return float(np.abs(P - ref).max())
    p, q = ref - ref.mean(0), P - P.mean(0)
    U, _, Vt = np.linalg.svd(q.T @ p)
    D = np.diag([1, 1, np.sign(np.linalg.det(U @ Vt))])
    return float(np.abs(q @ (U @ D @ Vt) - p).max())


def residual(tissue, loads) -> float:
    F, M = et.forces(tissue, loads)
    return float(max(np.linalg.norm(F, axis=1).max(), np.linalg.norm(M, axis=1).max()))


class Recorder:
    """First time the residual falls below each tolerance, with the state then."""

    def __init__(self, t0: float):
        self.t0, self.hits = t0, {}

    def __call__(self, res: float, positions: np.ndarray) -> None:
        for tol in TOLS:
            if tol not in self.hits and res <= tol:
                self.hits[tol] = (time.perf_counter() - self.t0, res, positions.copy())


# ----------------------------------------------------------------- methods
def run_newton(tissue, loads, solver: str, budget: float):
    rows = {}
    for tol in TOLS:
        r = et.equilibrate(tissue, loads, tol=tol, linear_solver=solver, max_time=budget)
        if r.converged:
            rows[tol] = (r.wall_time, r.residual, r.tissue.positions)
    return rows


def run_rk4(tissue, loads, budget: float):
    rec = Recorder(time.perf_counter())
    et.equilibrate(tissue, loads, method="rk4", tol=min(TOLS), max_time=budget, max_steps=10**9,
                   record_every=10**9, callback=lambda step, res, work: rec(res, work.positions))
    return rec.hits


def _unknowns(tissue, loads):
    free_r = loads.free_translation
    free_q = loads.free_rotation
    return free_r, free_q, int(free_r.sum() + free_q.sum())


def _state(tissue, loads, x, R0):
    free_r, free_q, _ = _unknowns(tissue, loads)
    work = tissue.copy()
    nr = int(free_r.sum())
    work.positions = tissue.positions.copy()
    work.positions[free_r] += x[:nr]
    phi = np.zeros((tissue.n_particles, 3))
    phi[free_q] = x[nr:]
    work.orientations = expmap(phi) @ R0
    return work, phi


def _left_jacobian(phi):
    """J_l(phi): spatial angular velocity = J_l(phi) dphi/dt for R = exp([phi]x) R0."""
    a = np.linalg.norm(phi, axis=1)
    small = a < 1e-6
    s = np.where(small, 1.0, a)
    c1 = np.where(small, 0.5, (1 - np.cos(s)) / s**2)
    c2 = np.where(small, 1 / 6, (s - np.sin(s)) / s**3)
    K = hat(phi)
    return np.eye(3) + c1[:, None, None] * K + c2[:, None, None] * (K @ K)


def run_lbfgs(tissue, loads, budget: float):
    from scipy.optimize import minimize

    free_r, free_q, n = _unknowns(tissue, loads)
    R0 = tissue.orientations.copy()
    rec = Recorder(time.perf_counter())

    def fun(x):
        work, phi = _state(tissue, loads, x, R0)
        F, M = et.forces(work, loads, constrained=False)
        g_phi = -np.einsum("nji,nj->ni", _left_jacobian(phi), M)  # dE/dphi = -J^T M
        F_c, M_c = F * free_r, M * free_q
        rec(max(np.linalg.norm(F_c, axis=1).max(), np.linalg.norm(M_c, axis=1).max()), work.positions)
        if time.perf_counter() - rec.t0 > budget or len(rec.hits) == len(TOLS):
            raise StopIteration
        return et.energy(work, loads), np.concatenate([-F[free_r], g_phi[free_q]])

    try:
        minimize(fun, np.zeros(n), jac=True, method="L-BFGS-B",
                 options={"maxiter": 10**7, "maxfun": 10**7, "ftol": 0.0, "gtol": 0.0, "maxcor": 20})
    except StopIteration:
        pass
    return rec.hits


def run_lsoda(tissue, loads, budget: float):
    from scipy.integrate import LSODA

    free_r, free_q, n = _unknowns(tissue, loads)
    R0 = tissue.orientations.copy()
    rec = Recorder(time.perf_counter())

    def rhs(t, x):  # eqs relaxF, relaxM with the rotation vector phi, as the paper
        work, _ = _state(tissue, loads, x, R0)
        F, M = et.forces(work, loads)
        return np.concatenate([F[free_r], M[free_q]])

    solver = LSODA(rhs, 0.0, np.zeros(n), t_bound=1e12, rtol=1e-8, atol=1e-12)
    while solver.status == "running" and time.perf_counter() - rec.t0 < budget and len(rec.hits) < len(TOLS):
        solver.step()
        work, _ = _state(tissue, loads, solver.y, R0)
        rec(residual(work, loads), work.positions)
    return rec.hits


METHODS = {
    "newton-cholmod": lambda t, lo, b: run_newton(t, lo, "cholmod", b),
    "newton-amg": lambda t, lo, b: run_newton(t, lo, "amg", b),
    "newton-superlu": lambda t, lo, b: run_newton(t, lo, "superlu", b),
    "rk4": run_rk4,
    "lsoda": run_lsoda,
    "l-bfgs": run_lbfgs,
}


def check_arguments(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """Stop with a usage error naming an unknown scene letter or method (``--budget``: its type)."""
    if not args.scenes:
        parser.error(f"--scenes: give at least one scene letter of {SCENES}")
    bad = sorted(set(args.scenes) - set(SCENES))
    if bad:
        parser.error(f"--scenes: no scene {', '.join(bad)}; known: {SCENES}")
    unknown = [m for m in args.methods.split(",") if m not in METHODS]
    if unknown:
        parser.error(f"--methods: no method {', '.join(unknown)}; known: {', '.join(METHODS)}")


def main(argv: list[str] | None = None) -> list[dict]:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--budget", type=positive_finite, default=None,
                        help="wall seconds per method and scene (default 300, 2 with --quick)")
    parser.add_argument("--scenes", default="abcd")
    parser.add_argument("--methods", default=",".join(METHODS))
    parser.add_argument("--quick", action="store_true", help="small sheets (smoke test)")
    parser.add_argument("--out", type=Path, default=None,
                        help="output folder (default results/, results/quick/bench_work_precision/ with --quick)")
    args = parser.parse_args(argv)
    check_arguments(parser, args)
    if args.budget is None:
        args.budget = 2.0 if args.quick else 300.0
    if args.quick:
        args.out = common.output_dir(NAME, True, args.out)
    else:
        args.out = args.out or common.RESULTS
        args.out.mkdir(parents=True, exist_ok=True)
    rows = []
    methods = args.methods.split(",")
    bar = progress(len(args.scenes) * len(methods), "work-precision", unit="run")
    for name in args.scenes:
        tissue, loads, free = scene(name, args.quick)
        ref = et.equilibrate(tissue, loads, tol=1e-13, raise_on_failure=True).tissue.positions
        print(f"scene {name}: N={tissue.n_particles} L={tissue.n_links}")
        for method in methods:
            bar.set_postfix_str(f"scene {name}, {method}")
            hits = METHODS[method](tissue, loads, args.budget)
            bar.update()
            for tol in TOLS:
                if tol in hits:
                    wall, res, P = hits[tol]
                    rows.append(dict(scene=name, method=method, tol=tol, reached=True, wall_s=wall, residual=res,
                                     error=error(P, ref, free)))
                else:
                    rows.append(dict(scene=name, method=method, tol=tol, reached=False, wall_s=np.nan,
                                     residual=np.nan, error=np.nan))
            got = [r for r in rows if r["scene"] == name and r["method"] == method and r["reached"]]
            print(f"  {method:>15}: " + "  ".join(f"{r['tol']:.0e}:{r['wall_s']:.3g}s/err {r['error']:.1e}"
                                                  for r in got) + ("" if len(got) == len(TOLS) else
                                                                   f"  (not reached within {args.budget:.0f} s: "
                                                                   f"{len(TOLS) - len(got)} tolerances)"))
    bar.close()
    print(f"wrote {et.sweep.to_csv(rows, args.out / 'work_precision.csv')}")
    speedups(rows, args.budget)
    plot(rows, args.out)
    return rows


def speedups(rows, budget: float) -> None:
    """Speed-up of Newton (CHOLMOD) over each method at errors 1e-6 and 1e-10:
    the fastest run of each method whose error is at or below the target; a
    method that never got there within ``budget`` gets the lower bound
    ``budget / Newton's time``."""
    for name in sorted({r["scene"] for r in rows}):
        for target in (1e-6, 1e-10):
            def best(method, target=target, name=name):
                ok = [r["wall_s"] for r in rows if r["scene"] == name and r["method"] == method and r["reached"]
                      and r["error"] <= target]
                return min(ok) if ok else None
            newton = best("newton-cholmod")
            parts = []
            for method in sorted({r["method"] for r in rows} - {"newton-cholmod"}):
                other = best(method)
                if other and newton:
                    parts.append(f"{method} {other / newton:.1f}x")
                else:
                    parts.append(f"{method} not reached" + (f" (> {budget / newton:.0f}x)" if newton else ""))
            print(f"  scene {name} error <= {target:.0e}: Newton {newton if newton is None else f'{newton:.3g} s'}; "
                  + ", ".join(parts))


def plot(rows, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    for name in sorted({r["scene"] for r in rows}):
        fig, ax = plt.subplots(figsize=(6, 4.5))
        for method in sorted({r["method"] for r in rows}):
            pts = [(r["wall_s"], max(r["error"], 1e-16)) for r in rows
                   if r["scene"] == name and r["method"] == method and r["reached"]]
            if pts:
                x, y = zip(*sorted(pts), strict=True)
                ax.loglog(x, y, "o-", label=method)
        ax.set_xlabel("wall time (s)")
        ax.set_ylabel("max position error (cell sizes)")
        ax.set_title(f"work-precision, scene {name}")
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(out / f"work_precision_{name}.png", dpi=120)
        plt.close(fig)


if __name__ == "__main__":
    main()
