"""One morphogenetic fold by continuation in a rest-length change (apical constriction analogue).

Mechanism. In a single layer of particles (``random_sheet``) a change of the links' rest lengths is
symmetric under ``z -> -z``: the path of a shrinking (``single_shrink``) or growing
(``single_growth``) stripe stays planar. Either compresses part of the sheet in its plane (a
growing stripe is squeezed by its surroundings; a shrinking one pulls its neighbours together along
it), so the planar state loses stability at a bifurcation, where the sheet can buckle up or down
alike: no side is preferred, so there is no fold direction. Apical constriction bends an epithelium
because the cells' apical sides shrink and their basal sides do not: the cells become wedges. The
minimal version in this model is a differential between two layers: a **bilayer** of a basal
particle layer (z = 0) and an apical one (z = ``H``) above it (the same random points, linked by 3D
Delaunay links closer than 2 cell sizes: in-layer, vertical and oblique links), so that each column
of two particles is a cell with an apical and a basal side. The parameter ``s`` shrinks the rest
lengths of the apical links (both ends in the apical layer) whose midpoints lie within
``HALF_WIDTH`` of the middle in x: ``Loads.rest_scale = 1 - s`` there, 1 elsewhere. The body is
free (its rigid motions pinned by the continuation).

Measure: the fold angle, the difference of the slopes (degrees) of least-squares lines ``z(x)``
through the particles of the two outer parts (``|x - x_c| > OUTER``). Kinematic estimate of a hinge
whose basal side keeps its length while the apical side of width ``w = 2 HALF_WIDTH`` shortens by
``s w``: ``theta = s w / H`` (radians, small angles).

Run: ``python studies/fold.py [--quick] [--workers N] [--out DIR]``. Writes ``results/fold/``
(``--quick``: ``results/quick/fold/``): ``runs.jsonl``, ``runs.csv``, ``summary.csv``, ``fold.png``
(3D view of the folded bilayer and the fold angle along the path), ``path_bilayer_seed0.npz`` and
the ParaView series ``fold.pvd`` (one ``.vtu`` per path point of the first bilayer; tensions with
the scaled rest lengths).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

import equitissue as et
from equitissue.build import delaunay_links, sheet_points

sys.path.insert(0, str(Path(__file__).resolve().parent))
import common  # noqa: E402

NAME = "fold"
H = 1.0
HALF_WIDTH = 1.5
OUTER = 3.0
VALUES = ("angle_end", "slope_over_kinematic", "stable_fraction", "bifurcations", "limit_points", "s_first_critical",
          "points", "factorizations", "wall_time", "seconds_per_point")


def bilayer(n: int, seed: int, k1: float) -> et.Tissue:
    """A basal layer of ``n`` random points (``sheet_points``) at z = 0 and its copy at z = ``H``, 3D Delaunay links."""
    flat = sheet_points(n, seed=seed)
    basal = np.column_stack([flat[:, :2], np.zeros(n)])
    points = np.vstack([basal, basal + [0.0, 0.0, H]])
    return et.Tissue(points, delaunay_links(points, 2.0), k1=k1, k2=k1, k3=1.0)


def stripe_links(tissue: et.Tissue, apical_only: bool) -> np.ndarray:
    """Links whose midpoint is within ``HALF_WIDTH`` of the middle in x (and, for the bilayer, both ends apical)."""
    ends = tissue.positions[tissue.links]
    mid = ends.mean(axis=1)
    centre = float(np.median(tissue.positions[:, 0]))
    sel = np.abs(mid[:, 0] - centre) < HALF_WIDTH
    return sel & (ends[:, :, 2] > 0.5 * H).all(axis=1) if apical_only else sel


def fold_angle(reference: et.Tissue):
    """``measure(state)``: the fold angle (degrees) between the two outer parts (module docstring)."""
    x = reference.positions[:, 0]
    centre = float(np.median(x))
    parts = (x < centre - OUTER, x > centre + OUTER)

    def angle(state: et.Tissue) -> float:
        slopes = []
        for sel in parts:
            A = np.column_stack([state.positions[sel, 0], np.ones(int(sel.sum()))])
            slopes.append(float(np.degrees(np.arctan(np.linalg.lstsq(A, state.positions[sel, 2], rcond=None)[0][0]))))
        return slopes[1] - slopes[0]

    return angle


def scene(kind: str, n: int, seed: int, k1: float):
    """``(tissue, loads_at)`` of a case: ``bilayer`` (apical stripe shrinks), ``single_shrink``, ``single_growth``."""
    if kind == "bilayer":
        tissue = bilayer(n, seed, k1)
    elif kind in ("single_shrink", "single_growth"):
        tissue = et.random_sheet(n, seed=seed, k1=k1, k2=k1, k3=1.0)
    else:
        raise ValueError(f"kind must be 'bilayer', 'single_shrink' or 'single_growth', not {kind!r}")
    stripe = stripe_links(tissue, kind == "bilayer")
    sign = 1.0 if kind == "single_growth" else -1.0
    return tissue, lambda s: et.Loads(tissue, rest_scale=np.where(stripe, 1.0 + sign * s, 1.0))


def task(kind: str, n: int, seed: int, k1: float, s_max: float, save: str | None = None) -> dict:
    """One continuation from s = 0 to ``s_max``: the fold angle along it, stability, critical points."""
    t0 = time.perf_counter()
    tissue, loads_at = scene(kind, n, seed, k1)
    angle = fold_angle(tissue)
    path = et.continuation(tissue, loads_at, 0.0, s_max, step=s_max / 20, max_points=300, planar=False,
                           progress=False, measure=angle)
    s, theta = path.parameter, path.measure
    early = (s > 0) & (s <= 0.25 * s_max + 1e-12)  # the initial slope, least squares through the origin
    slope = float(s[early] @ np.radians(theta[early]) / (s[early] @ s[early])) if early.any() else np.nan
    critical = np.sort(np.concatenate([path.bifurcations, path.limit_points])).astype(int)
    out = dict(angle_end=float(theta[-1]), s_end=float(s[-1]), slope_over_kinematic=slope / (2 * HALF_WIDTH / H),
               stable_fraction=float(path.stable.mean()), bifurcations=len(path.bifurcations),
               limit_points=len(path.limit_points),
               s_first_critical=float(s[critical[0]]) if len(critical) else np.nan, points=len(path),
               factorizations=int(path.factorizations.sum()), message=path.message,
               seconds_per_point=float(np.median(path.seconds[1:])), n_particles=tissue.n_particles,
               n_links=tissue.n_links, stripe_links=int(np.count_nonzero(loads_at(0.5).rest_scale != 1.0)),
               parameter=s.tolist(), angle=theta.tolist(), wall_time=time.perf_counter() - t0)
    if save:
        out_dir = Path(save)
        path.save(out_dir / f"path_{kind}_seed{seed}.npz")
        frames = [(float(si), loads_at(float(si)).applied_to(path.states[i]), loads_at(float(si)))
                  for i, si in enumerate(s)]
        et.vtk.write_series(out_dir / "fold.pvd", frames)
    return out


def grid(quick: bool, out: Path) -> list[dict]:
    if quick:
        return [dict(kind="bilayer", n=100, seed=0, k1=0.01, s_max=0.2, save=str(out)),
                dict(kind="single_shrink", n=100, seed=0, k1=0.01, s_max=0.2, save=None)]
    cases = [dict(kind="bilayer", n=400, seed=s, k1=0.01, s_max=0.6, save=str(out) if s == 0 else None)
             for s in range(3)]
    cases += [dict(kind=k, n=400, seed=s, k1=0.01, s_max=0.3, save=None) for k in ("single_shrink", "single_growth")
              for s in range(3)]
    return cases


def figure(records: list[dict], out: Path):
    """a: the folded bilayer (last point of the first run) in 3D; b: fold angle against the apical shrinkage."""
    plt = common.pyplot()
    fig = plt.figure(figsize=(12, 5))
    a = fig.add_subplot(1, 2, 1, projection="3d")
    b = fig.add_subplot(1, 2, 2)
    saved = sorted(out.glob("path_bilayer_seed*.npz"))
    if saved:
        path = et.Path.load(saved[0])
        state = path.states[len(path) - 1]
        P = state.positions
        apical = path.reference.positions[:, 2] > 0.5 * H
        for sel, colour, label in ((~apical, "C0", "basal"), (apical, "C3", "apical")):
            a.scatter(P[sel, 0], P[sel, 1], P[sel, 2], s=4, c=colour, label=label)
        stripe = stripe_links(path.reference, True)
        for i, j in path.reference.links[stripe]:
            a.plot(*P[[i, j]].T, color="k", lw=0.6)
        a.set_title(f"a  bilayer at s = {path.parameter[-1]:.2f} (black: shrinking apical links)", fontsize=9)
        a.set_xlabel("x")
        a.set_ylabel("y")
        a.set_zlabel("z")
        a.legend(fontsize=7)
        span = np.ptp(P, axis=0).max() / 2
        centre = P.mean(axis=0)
        a.set_xlim(centre[0] - span, centre[0] + span)
        a.set_ylim(centre[1] - span, centre[1] + span)
        a.set_zlim(centre[2] - span, centre[2] + span)
    for rec in records:
        p, r = rec["params"], rec["result"]
        style = {"bilayer": "C3", "single_shrink": "C0", "single_growth": "C2"}[p["kind"]]
        b.plot(r["parameter"], r["angle"], color=style, lw=1, label=f"{p['kind']} seed {p['seed']}")
    s = np.linspace(0, max(rec["params"]["s_max"] for rec in records), 50)
    b.plot(s, np.degrees(s * 2 * HALF_WIDTH / H), "k:", lw=1, label="kinematic s w / H")
    b.set_xlabel("rest-length change s (apical stripe: 1 - s)")
    b.set_ylabel("fold angle (degrees)")
    b.set_ylim(bottom=min(-5.0, b.get_ylim()[0]))
    b.legend(fontsize=6)
    b.set_title("b  fold angle along the path", fontsize=9)
    fig.tight_layout()
    return fig


def run(quick: bool = False, out: Path | None = None, *, scheduler=None, workers: int | None = None,
        quiet: bool = False) -> dict:
    """Run the study (:mod:`common` outputs).

    Parameters
    ----------
    quick : bool
        A 2 x 100-particle bilayer to s = 0.2 and a 100-particle single layer (seconds).
    out : Path, optional
        Output folder (default ``results/fold/``, quick ``results/quick/fold/``).
    scheduler, workers, quiet
        Sweep options (:func:`equitissue.sweep.run_sweep`).

    Returns
    -------
    dict
        ``records``, ``rows`` (summary by kind), ``out``, ``png``, ``files``, ``wall_time``.
    """
    study = common.Study(NAME, quick, out)
    records = study.sweep(task, grid(quick, study.out), scheduler=scheduler, workers=workers, quiet=quiet)
    rows = study.summary(records, ("kind", "n", "k1", "s_max"), VALUES)
    study.files.extend(sorted(study.out.glob("*.npz")) + sorted(study.out.glob("*.pvd")))
    study.figure(figure(records, study.out))
    return study.result(records=records, rows=rows)


def table(rows: list[dict]) -> str:
    lines = [f"{'kind':>14} {'N':>4} {'s_max':>5} {'angle at s_max':>18} {'slope/kin':>14} {'stable':>6} "
             f"{'bif':>4} {'lim':>4} {'s_crit':>8} {'pts':>5} {'s/pt':>7}"]
    for r in rows:
        lines.append(f"{r['kind']:>14} {r['n']:>4} {r['s_max']:>5g} {r['angle_end_mean']:>8.2f} +- "
                     f"{r['angle_end_std']:<6.2f} {r['slope_over_kinematic_mean']:>6.3f} +- "
                     f"{r['slope_over_kinematic_std']:<5.3f} {r['stable_fraction_mean']:>6.2f} "
                     f"{r['bifurcations_mean']:>4.1f} {r['limit_points_mean']:>4.1f} "
                     f"{r['s_first_critical_mean']:>8.4f} {r['points_mean']:>5.0f} {r['seconds_per_point_mean']:>7.3f}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> dict:
    """Command line: ``--quick``, ``--out``, ``--scheduler``, ``--workers``; prints the table."""
    parser = common.parser(__doc__)
    args = parser.parse_args(argv)
    res = run(**common.sweep_options(args))
    print(table(res["rows"]))
    common.print_done(res)
    return res


if __name__ == "__main__":
    main()
