"""Wrinkling of the stretched soft sheet (k1/k3 <~ 1e-2), by arclength continuation in the stretch.

A sheet in 3D (six unknowns per particle) is stretched along x by holding its 10% x-stripes at
prescribed positions (``scenes.stretch`` with strain ``s > 0``, clamped ends: the stripes are held
in x, y and z and their rotations locked). The free edges are the two y-sides. The transverse
(Poisson) contraction of the span is held back at the stripes, which is what compresses a clamped
stretched sheet across the stretch (Cerda & Mahadevan's wrinkles, crests along x). ``et.continuation``
follows the planar branch (it stays planar by symmetry) from ``s = 0`` to ``s_max`` and locates every
change of the inertia of the 6N stiffness matrix by bisection.

At every located bifurcation the new mode is the eigenvector of the eigenvalue nearest zero of the
stiffness matrix there (``et.stiffness_matrix``, shift-invert ``eigsh``). It is described by its
z-part ``z_i`` per particle (weights ``w_i = z_i^2 / sum z^2``):

* ``participation``: ``1 / (N sum w_i^2)``, the fraction of particles that move (1: all equally);
* ``edge_weight``: the weight within ``EDGE`` cell sizes of a free edge (y-sides);
* ``kind``: ``"edge"`` if ``edge_weight > 1/2``, else ``"local"`` if ``participation < LOCAL``,
  else ``"bulk"`` (a wrinkle);
* wrinkle wavelength (``"bulk"`` modes), across the stretch (along y) over the middle half of the
  span in x: ``wavelength``, twice the mean spacing of the zeros of the mean z-profile (bins of
  ``BIN`` cell sizes), and ``wavelength_fft = 2 pi / q*`` from the peak of the
  mode's structure factor along y (:func:`profile_wavelength`).

Two sheets: random sheets (``random_sheet``, square, the scene of ``studies/RESULTS.md``'s finding
that the stretched soft sheet is a saddle in 3D), k1 = k2 in ``K1_RANDOM``, three seeds; and the
disorder-free triangular lattice (``triangular_sheet``, a 40 x 14 strip, aspect 3.5:1, the
geometry where clamped stretched sheets wrinkle), k1 = k2 in ``K1_LATTICE`` (no seeds: the lattice
is deterministic).

Run: ``python studies/wrinkling.py [--quick] [--workers N] [--out DIR]``. Writes
``results/wrinkling/`` (``--quick``: ``results/quick/wrinkling/``): ``runs.jsonl``, ``runs.csv``,
``summary.csv`` (by sheet and k1), ``modes.csv`` (every located bifurcation of every run),
``wrinkling.png``; prints a table.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
from scipy.sparse.linalg import eigsh

import equitissue as et

sys.path.insert(0, str(Path(__file__).resolve().parent))
import common  # noqa: E402

NAME = "wrinkling"
FRACTION = 0.1
EDGE = 1.5
LOCAL = 0.05
BIN = 0.5
K1_RANDOM = (1e-2, 1e-3, 1e-4, 1e-5)
K1_LATTICE = (1e-5, 2e-5, 3e-5, 1e-4)
VALUES = ("unstable", "s_first", "first_participation", "first_edge_weight", "first_is_edge", "first_is_local",
          "s_bulk", "bulk_participation", "half_waves", "wavelength", "wavelength_fft", "s_restable",
          "bifurcations", "points", "factorizations", "wall_time")


def make_sheet(sheet: str, n: int, seed: int, k1: float) -> et.Tissue:
    """``"random"``: ``random_sheet(n, seed)``; ``"lattice"``: a triangular strip of ``n`` x ``n // 3 + 1``."""
    if sheet == "random":
        return et.random_sheet(n, seed=seed, k1=k1, k2=k1, k3=1.0)
    if sheet == "lattice":
        return et.triangular_sheet(n, max(n // 3 + 1, 3), k1=k1, k2=k1, k3=1.0)
    raise ValueError(f"sheet must be 'random' or 'lattice', not {sheet!r}")


def nearest_mode(state: et.Tissue, loads: et.Loads) -> np.ndarray:
    """The eigenvector of the stiffness matrix's eigenvalue nearest zero, per particle block (N, 6)."""
    K, _, layout = et.stiffness_matrix(state, loads, planar=False, return_layout=True)
    _, v = eigsh(K, k=1, sigma=-1e-9, which="LM")
    return layout.expand(v[:, 0])


def describe(reference: et.Tissue, mode: np.ndarray) -> dict:
    """Participation, edge weight, kind and (bulk modes) wavelength of a mode's z-part (module docstring)."""
    x, y = reference.positions[:, 0], reference.positions[:, 1]
    z = mode[:, 2]
    w = z**2 / max(float(z @ z), 1e-300)
    edge = (y < y.min() + EDGE) | (y > y.max() - EDGE)
    out = dict(participation=float(1.0 / (len(z) * (w**2).sum())), edge_weight=float(w[edge].sum()),
               z_fraction=float(z @ z / max(float((mode**2).sum()), 1e-300)))
    out["kind"] = "edge" if out["edge_weight"] > 0.5 else "local" if out["participation"] < LOCAL else "bulk"
    out.update(profile_wavelength(x, y, z))
    return out


def profile_wavelength(x: np.ndarray, y: np.ndarray, z: np.ndarray) -> dict:
    """Half-waves and wavelengths of a mode's z across the stretch, over the middle half of the span in x.

    ``half_waves``: sign changes (plus one) of the mean z-profile along y in bins of ``BIN`` cell
    sizes (empty bins skipped; only bins above 10% of the largest |profile|); ``wavelength``: twice
    the mean distance between consecutive zeros of that profile (linear interpolation; NaN with
    fewer than two), the local wavelength where the mode lives (a mode may be localised).
    ``wavelength_fft = 2 pi / q*``, ``q*`` the peak of ``|sum_i z_i exp(i q y_i)|`` over
    ``2 pi / W <= q <= 2 pi`` (wavelengths from the width down to one cell size).
    """
    lo, hi = np.quantile(x, [0.25, 0.75])
    band = (x >= lo) & (x <= hi)
    yb, zb = y[band], z[band]
    W = float(y.max() - y.min())
    edges = np.arange(y.min(), y.max() + BIN, BIN)
    which = np.digitize(yb, edges) - 1
    filled = [k for k in range(len(edges) - 1) if np.any(which == k)]
    centre = np.array([yb[which == k].mean() for k in filled])
    prof = np.array([zb[which == k].mean() for k in filled])
    big = np.abs(prof) > 0.1 * np.abs(prof).max() if len(prof) and np.any(prof) else np.zeros(len(prof), bool)
    c, p = centre[big], prof[big]
    flips = np.flatnonzero(np.sign(p[1:]) != np.sign(p[:-1]))
    zeros = c[flips] - p[flips] * (c[flips + 1] - c[flips]) / (p[flips + 1] - p[flips])
    half = len(flips) + 1 if len(p) else 0
    q = np.linspace(2.0 * np.pi / W, 2.0 * np.pi, 600)
    power = np.abs(np.exp(1j * np.outer(q, yb)) @ zb)
    return dict(half_waves=half, wavelength=2.0 * float(np.mean(np.diff(zeros))) if len(zeros) > 1 else np.nan,
                wavelength_fft=float(2.0 * np.pi / q[np.argmax(power)]))


def stretch_at(tissue: et.Tissue, hold_edges: bool):
    """``loads_at(s)``: ``scenes.stretch(tissue, s)``; ``hold_edges``: the free y-edges (within ``EDGE``)
    also held in z (simply supported sides, which suppresses the edge modes)."""
    y = tissue.positions[:, 1]
    edge = (y < y.min() + EDGE) | (y > y.max() - EDGE)

    def loads_at(s: float) -> et.Loads:
        loads = et.scenes.stretch(tissue, s, FRACTION)
        return loads.fix(edge, "z") if hold_edges else loads

    return loads_at


def task(sheet: str, n: int, seed: int, k1: float, s_max: float, step: float, hold_edges: bool = False) -> dict:
    """One sheet: the planar branch to ``s_max``, every located bifurcation described."""
    t0 = time.perf_counter()
    tissue = make_sheet(sheet, n, seed, k1)
    loads_at = stretch_at(tissue, hold_edges)
    path = et.continuation(tissue, loads_at, 0.0, s_max, step=step, max_points=400, planar=False,
                           progress=False)
    modes = []
    for i in path.bifurcations:
        i = int(i)
        d = describe(tissue, nearest_mode(path.states[i], loads_at(float(path.parameter[i]))))
        modes.append(dict(d, s=float(path.parameter[i]), before=int(path.negative_modes[i - 1]),
                          after=int(path.negative_modes[i])))
    out = dict(n_particles=tissue.n_particles, bifurcations=len(modes), unstable=float(len(modes) > 0),
               points=len(path),
               factorizations=int(path.factorizations.sum()), message=path.message, modes=modes,
               **_first(modes), **_bulk(modes, path), wall_time=time.perf_counter() - t0)
    return out


def _first(modes: list[dict]) -> dict:
    """The first loss of stability: its strain and mode."""
    if not modes:
        return dict(s_first=np.nan, first_kind="none", first_participation=np.nan, first_edge_weight=np.nan,
                    first_is_edge=np.nan, first_is_local=np.nan)
    m = modes[0]
    return dict(s_first=m["s"], first_kind=m["kind"], first_participation=m["participation"],
                first_edge_weight=m["edge_weight"], first_is_edge=float(m["kind"] == "edge"),
                first_is_local=float(m["kind"] == "local"))


def _bulk(modes: list[dict], path) -> dict:
    """The first bulk (wrinkle) mode, its wavelength, and where the planar sheet is stable again."""
    bulk = [m for m in modes if m["kind"] == "bulk" and m["after"] > m["before"]]
    unstable = np.flatnonzero(path.negative_modes > 0)
    restable = np.nan
    if len(unstable) and unstable[-1] + 1 < len(path) and path.negative_modes[-1] == 0:
        restable = float(path.parameter[unstable[-1] + 1])
    if not bulk:
        return dict(s_bulk=np.nan, bulk_participation=np.nan, half_waves=np.nan, wavelength=np.nan,
                    wavelength_fft=np.nan, s_restable=restable)
    b = bulk[0]
    return dict(s_bulk=b["s"], bulk_participation=b["participation"], half_waves=b["half_waves"],
                wavelength=b["wavelength"], wavelength_fft=b["wavelength_fft"], s_restable=restable)


def grid(quick: bool) -> list[dict]:
    if quick:
        return [dict(sheet="random", n=400, seed=0, k1=1e-3, s_max=0.04, step=0.005, hold_edges=False),
                dict(sheet="lattice", n=40, seed=0, k1=1e-5, s_max=0.06, step=0.005, hold_edges=False)]
    return [dict(sheet="random", n=400, seed=s, k1=k1, s_max=0.3, step=0.005, hold_edges=False) for k1 in K1_RANDOM
            for s in range(3)] + \
        [dict(sheet="random", n=400, seed=s, k1=k1, s_max=0.3, step=0.005, hold_edges=True) for k1 in (1e-3, 1e-4)
         for s in range(3)] + \
        [dict(sheet="random", n=1100, seed=s, k1=1e-3, s_max=0.3, step=0.005, hold_edges=False) for s in range(3)] + \
        [dict(sheet="lattice", n=40, seed=0, k1=k1, s_max=0.3, step=0.005, hold_edges=False) for k1 in K1_LATTICE]


def mode_rows(records: list[dict]) -> list[dict]:
    """Every located bifurcation of every run, one row each (``modes.csv``)."""
    return [dict(rec["params"], **{k: v for k, v in m.items()}) for rec in records
            for m in rec["result"].get("modes", [])]


def figure(records: list[dict], out: Path):
    """a: every located bifurcation, strain against participation, by kind; b: the first bulk mode's z."""
    plt = common.pyplot()
    fig, (a, b) = plt.subplots(1, 2, figsize=(12, 4.8))
    marks = {"edge": "^", "local": "x", "bulk": "o"}
    for rec in records:
        p = rec["params"]
        for m in rec["result"].get("modes", []):
            a.plot(m["participation"], m["s"], marks[m["kind"]], color="C0" if p["sheet"] == "random" else "C3",
                   mfc="none", ms=5)
    for kind, mk in marks.items():
        a.plot([], [], mk, color="k", mfc="none", label=kind)
    a.plot([], [], "s", color="C0", label="random sheets")
    a.plot([], [], "s", color="C3", label="triangular lattice")
    a.set_xscale("log")
    a.set_xlabel("participation of the new mode (fraction of particles)")
    a.set_ylabel("strain s at the bifurcation")
    a.legend(fontsize=7)
    a.set_title("a  every located bifurcation of the planar branch", fontsize=9)
    shown = next((r for r in records if np.isfinite(r["result"].get("s_bulk", np.nan))), None)
    if shown is not None:
        p = shown["params"]
        tissue = make_sheet(p["sheet"], p["n"], p["seed"], p["k1"])
        mode = next(m for m in shown["result"]["modes"] if m["kind"] == "bulk")
        state_loads = stretch_at(tissue, p.get("hold_edges", False))(mode["s"])
        state = et.equilibrate(tissue, state_loads, planar=False).tissue
        z = nearest_mode(state, state_loads)[:, 2]
        sc = b.scatter(state.positions[:, 0], state.positions[:, 1], c=z, cmap="RdBu", s=12)
        fig.colorbar(sc, ax=b, label="z of the mode")
        b.set_aspect("equal")
        b.set_title(f"b  first bulk mode, {p['sheet']} k1 = {p['k1']:g}, s = {mode['s']:.4f}, "
                    f"wavelength {mode['wavelength']:.2f}", fontsize=9)
    b.set_xlabel("x (cell sizes)")
    b.set_ylabel("y")
    fig.tight_layout()
    return fig


def run(quick: bool = False, out: Path | None = None, *, scheduler=None, workers: int | None = None,
        quiet: bool = False) -> dict:
    """Run the study (:mod:`common` outputs).

    Parameters
    ----------
    quick : bool
        One N = 400 random sheet (k1 = 1e-3, seed 0) to s = 0.04 and the 40 x 14 lattice
        (k1 = 1e-5) to s = 0.06 (seconds).
    out : Path, optional
        Output folder (default ``results/wrinkling/``, quick ``results/quick/wrinkling/``).
    scheduler, workers, quiet
        Sweep options (:func:`equitissue.sweep.run_sweep`).

    Returns
    -------
    dict
        ``records``, ``rows`` (summary by sheet and k1), ``modes``, ``out``, ``png``, ``files``, ``wall_time``.
    """
    study = common.Study(NAME, quick, out)
    records = study.sweep(task, grid(quick), scheduler=scheduler, workers=workers, quiet=quiet)
    rows = study.summary(records, ("sheet", "n", "k1", "hold_edges"), VALUES)
    modes = mode_rows(records)
    if modes:
        study.table(modes, "modes")
    study.figure(figure(records, study.out))
    return study.result(records=records, rows=rows, modes=modes)


def table(rows: list[dict]) -> str:
    lines = [f"{'sheet':>8} {'N':>4} {'k1':>6} {'edges':>5} {'unst':>4} {'s_first':>18} {'edge':>5} {'local':>5} "
             f"{'s_bulk':>18} {'wavelength':>14} {'fft':>6} {'s_restable':>10}"]
    for r in rows:
        lines.append(f"{r['sheet']:>8} {r['n']:>4} {r['k1']:>6g} {'held' if r['hold_edges'] else 'free':>5} "
                     f"{r['unstable_mean']:>4.2f} {r['s_first_mean']:>8.4f} +- "
                     f"{r['s_first_std']:<6.4f} {r['first_is_edge_mean']:>5.2f} {r['first_is_local_mean']:>5.2f} "
                     f"{r['s_bulk_mean']:>8.4f} +- {r['s_bulk_std']:<6.4f} {r['wavelength_mean']:>6.2f} +- "
                     f"{r['wavelength_std']:<5.2f} {r['wavelength_fft_mean']:>6.2f} {r['s_restable_mean']:>10.4f}")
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
