"""Plasticity at tissue scale (issue 13): the kept Delaunay triangulation, the kept factorisation on
free sheets, the per-phase timings and the benchmark's quick mode."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

import equitissue as et
from equitissue.build import delaunay_links
from equitissue.plasticity import Plasticity, PlasticityParams
from equitissue.plasticity.neighbours import PlanarDelaunay
from equitissue.plasticity.reequilibrate import Reequilibrator, sparsity_pattern
from equitissue.plasticity.regauge import FreeSheetMemory
from equitissue.plasticity.state import PHASES, Counters
from equitissue.solvers.factor_memory import FactorMemory

HERE = Path(__file__).parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent / "studies"))
from test_checkpoint import assert_same_run  # noqa: E402


# ------------------------------------------------------------ kept Delaunay
@pytest.mark.parametrize(("n", "jitter", "seed"), [(300, 3e-4, 0), (300, 3e-3, 1), (1000, 1e-3, 2), (200, 3e-2, 3)])
def test_kept_triangulation_gives_qhulls_edges_at_every_step(n, jitter, seed):
    """Random moves of every particle (small: kept and flipped; large: hull repairs and Qhull reruns)."""
    points = et.random_sheet(n, seed=seed).positions.copy()
    rng = np.random.default_rng(seed)
    tri = PlanarDelaunay()
    for _ in range(25):
        points[:, :2] += rng.normal(scale=jitter, size=(n, 2))
        assert np.array_equal(tri.edges(points), delaunay_links(points, math.inf, dims=2))
    assert tri.kept > 0  # it was actually used, not only Qhull


def test_kept_triangulation_repairs_hull_changes():
    """Points pushed across the hull and pulled inside it: repaired without Qhull, same edges."""
    sheet = et.random_sheet(200, seed=4).positions.copy()
    tri = PlanarDelaunay()
    tri.edges(sheet)
    centre = sheet[:, :2].mean(axis=0)
    radius = np.linalg.norm(sheet[:, :2] - centre, axis=1)
    outer = np.argsort(radius)[-12:]
    for factor in (1.02, 0.97, 1.01):
        sheet[outer, :2] = centre + factor * (sheet[outer, :2] - centre)
        assert np.array_equal(tri.edges(sheet), delaunay_links(sheet, math.inf, dims=2))
    assert tri.kept >= 1 and tri.flips > 0


def test_kept_triangulation_rejects_bad_positions():
    with pytest.raises(ValueError, match="finite"):
        PlanarDelaunay().edges(np.full((5, 3), np.nan))
    with pytest.raises(ValueError, match="shape"):
        PlanarDelaunay().edges(np.zeros((5, 4)))


# ------------------------------------------------ kept factor on free sheets
def test_free_sheets_use_the_regauged_memory_and_loaded_ones_do_not():
    sheet = et.random_sheet(60, seed=1)
    params = PlasticityParams().resolved(sheet)
    free = Reequilibrator(params, et.Loads(sheet), sparsity_pattern(sheet, params), Counters())
    clamped = Reequilibrator(params, et.scenes.clamp(sheet), sparsity_pattern(sheet, params), Counters())
    assert isinstance(free.workspace.memory, FreeSheetMemory)
    assert type(clamped.workspace.memory) is FactorMemory


@pytest.mark.parametrize("build", [lambda: et.random_sheet(150, seed=2), lambda: et.random_ball(120, seed=1)],
                         ids=["planar sheet", "3D ball"])
def test_free_sheet_reuses_the_factor_and_reaches_the_same_equilibria(build):
    """Fewer factorisations than one per event, and the same states as plain Newton (to tolerance)."""
    sheet = build()
    kept = Plasticity(PlasticityParams()).run(sheet, events=25, seed=5, progress=False)
    plain = Plasticity(PlasticityParams(reuse_factor=False)).run(sheet, events=25, seed=5, progress=False)
    assert kept.stats["factorizations_per_step"] < 0.6 < plain.stats["factorizations_per_step"]
    assert np.array_equal(kept.events["kind"], plain.events["kind"])
    assert np.array_equal(kept.tissue.links, plain.tissue.links)
    np.testing.assert_allclose(kept.tissue.positions, plain.tissue.positions, atol=1e-7)
    assert np.all(kept.events["residual"] <= PlasticityParams().tol)


def test_free_sheet_resume_is_bit_identical(tmp_path):
    sheet = et.random_sheet(120, seed=3)
    full = Plasticity().run(sheet, events=40, seed=2, progress=False)
    Plasticity().run(sheet, events=20, seed=2, progress=False, checkpoint=tmp_path / "ck.npz")
    resumed = Plasticity.resume(tmp_path / "ck.npz", events=40)
    assert_same_run(full, resumed)


# ------------------------------------------------------------ phase timings
def test_phase_timings_cover_the_step():
    sheet = et.random_sheet(100, seed=1)
    run = Plasticity().run(sheet, events=20, seed=1, progress=False)
    phases = run.stats["phase_wall_per_step"]
    assert set(phases) <= set(PHASES) and {"candidates", "newton_solve", "gauge", "bookkeeping"} <= set(phases)
    assert all(v >= 0 for v in phases.values())
    total = sum(phases.values()) * run.n_steps
    assert 0.5 * run.stats["wall_time"] < total <= 1.01 * run.stats["wall_time"]


def test_unknown_phase_is_an_error():
    with pytest.raises(ValueError, match="unknown phase 'solving'"):
        Counters().add_phase("solving", 1.0)


# ------------------------------------------------------------ benchmark
def test_bench_plasticity_quick(tmp_path, monkeypatch):
    import bench_plasticity
    import common

    monkeypatch.setattr(common, "RESULTS", tmp_path)
    res = bench_plasticity.run(quick=True, quiet=True)
    assert res["out"] == tmp_path / "quick" / "bench_plasticity"
    assert not (tmp_path / "bench_plasticity").exists()
    assert {p.name for p in res["files"]} == {"runs.csv", "summary.csv", "summary.md"}
    assert all(p.stat().st_size > 0 for p in res["files"])
    assert [(r["scene"], r["runs"]) for r in res["rows"]] == [("fig5", 3), ("fig8", 3)]
    for r in res["runs"]:
        assert r["events"] == 40 and r["cost"] > 0 and r["events_per_s"] > 0
        phases = sum(r[f"cost_{p}"] for p in PHASES)
        assert 0.5 * r["cost"] < phases <= 1.01 * r["cost"]  # the phases account for the step
    with pytest.raises(ValueError, match="scene must be one of"):
        bench_plasticity.scene("fig6", 50)


def test_bench_plasticity_tolerance_is_passed_to_the_runs(tmp_path):
    import bench_plasticity

    res = bench_plasticity.run(out=tmp_path, sizes=(120,), scenes=("fig8",), runs=1, events={120: 10}, quiet=True,
                               tol=1e-6)
    loose = res["runs"][0]
    tight = bench_plasticity.run(out=tmp_path, sizes=(120,), scenes=("fig8",), runs=1, events={120: 10},
                                 quiet=True)["runs"][0]
    assert loose["tol"] == 1e-6 and tight["tol"] == 1e-9
    assert loose["iterations_per_event"] < tight["iterations_per_event"]


# ------------------------------------------------------------ local relaxation
def test_neighbourhood_counts_link_hops():
    from equitissue.plasticity.reequilibrate import neighbourhood

    links = np.array([[0, 1], [1, 2], [2, 3], [3, 4], [5, 6]])
    chain = et.Tissue(np.c_[np.arange(7.0), np.zeros(7), np.zeros(7)], links=links)  # a chain and a pair
    assert neighbourhood(chain, (2, 2), 0).tolist() == [False, False, True, False, False, False, False]
    assert np.flatnonzero(neighbourhood(chain, (2, 2), 1)).tolist() == [1, 2, 3]
    assert np.flatnonzero(neighbourhood(chain, (0, 6), 2)).tolist() == [0, 1, 2, 5, 6]


@pytest.fixture(scope="module")
def clamped():
    sheet = et.random_sheet(150, seed=3)
    stretched = et.equilibrate(sheet, et.scenes.uniaxial(sheet, force=1.5 * et.force_unit(sheet))).tissue
    return stretched, et.scenes.clamp(stretched)


def test_local_relaxation_moves_only_the_neighbourhood(clamped):
    from equitissue.plasticity.reequilibrate import neighbourhood

    tissue, loads = clamped
    start = et.equilibrate(tissue, loads, tol=1e-9).tissue  # the run's own start (it equilibrates first)
    run = Plasticity(PlasticityParams(local_hops=2)).run(start, loads, events=1, seed=7, progress=False)
    ev = run.events
    a, b = int(ev["a"][0]), int(ev["b"][0])
    before = start.copy()
    if ev["kind"][0] == 1:  # an insertion: the hops count along the new link too
        before.add_links(np.array([[a, b]]), k1=0.01, k2=0.01, k3=1.0, f_star=1.0)
    near = neighbourhood(before, (a, b), 2)
    moved = np.any(run.tissue.positions != start.positions, axis=1)
    assert moved[near].any() and not moved[~near].any()


def test_local_solve_reports_the_anchor_forces_as_reactions(clamped):
    """The temporary holds of a local solve are not reactions of the run's loads."""
    tissue, loads = clamped
    start = et.equilibrate(tissue, loads, tol=1e-9).tissue
    params = PlasticityParams(local_hops=1).resolved(start)
    solver = Reequilibrator(params, loads, sparsity_pattern(start, params), Counters())
    a, b = (int(x) for x in start.links[0])
    target = start.copy()
    target.remove_links([0])
    eq, substeps = solver.relax_local(start, target, start, 0, (a, b))
    assert eq.converged and substeps == 0
    np.testing.assert_array_equal(eq.reactions, loads.anchor_forces(eq.tissue.positions))


def test_local_relaxation_resumes_bit_for_bit(clamped, tmp_path):
    tissue, loads = clamped
    params = PlasticityParams(local_hops=3)
    full = Plasticity(params).run(tissue, loads, events=30, seed=2, progress=False)
    Plasticity(params).run(tissue, loads, events=15, seed=2, progress=False, checkpoint=tmp_path / "ck.npz")
    assert_same_run(full, Plasticity.resume(tmp_path / "ck.npz", events=30))


def test_local_relaxation_bad_input(clamped):
    tissue, loads = clamped
    for bad in (0, -1, 2.5, True):
        with pytest.raises(ValueError, match="local_hops"):
            PlasticityParams(local_hops=bad)
    with pytest.raises(ValueError, match="local_hops needs loads without fixed"):
        Plasticity(PlasticityParams(local_hops=2)).run(tissue, loads.copy().fix([0]), events=1, progress=False)


def test_fig5_local_quick(tmp_path, monkeypatch):
    import common
    import fig5_local

    monkeypatch.setattr(common, "RESULTS", tmp_path)
    res = fig5_local.run(quick=True)
    assert res["out"] == tmp_path / "quick" / "fig5_local" and not (tmp_path / "fig5_local").exists()
    assert [r["hops"] for r in res["rows"]] == ["global", 3, 1]
    assert all(r["events"] > 10 and np.isfinite(r["tau"]) for r in res["runs"])



def test_kept_triangulation_reuses_its_edge_list_only_while_unchanged():
    points = et.random_sheet(300, seed=6).positions.copy()
    tri = PlanarDelaunay()
    first = tri.edges(points)
    same = tri.edges(points + [1e-12, 0.0, 0.0])
    assert same is first  # nothing repaired: the same list
    moved = points.copy()
    moved[:, :2] += np.random.default_rng(2).normal(scale=3e-2, size=(300, 2))
    assert np.array_equal(tri.edges(moved), delaunay_links(moved, math.inf, dims=2))


def test_regauged_stale_factor_solves_with_the_kept_matrix_in_the_new_pins():
    """Across a change of pins the stale kept factor is ``K_f[F, F]^-1`` (F: the unknowns not pinned
    now): symmetric positive definite, so it can precondition CG. (Exactly so where the rigid modes are
    null vectors of ``K_f``, as at the stress-free start here; at an equilibrium to its tolerance.)"""
    from equitissue.mechanics.terms import link_terms
    from equitissue.solvers.assembly import DofLayout
    from equitissue.solvers.linsolve import make_solver

    t = et.random_sheet(40, seed=2)
    n, b = t.n_particles, 3
    solver = make_solver("superlu", n * b)
    layout = DofLayout(n, t.links, True, np.ones((n, b), bool), solver.triangle, pattern_links=t.links)
    H = link_terms(t, planar=True, twist=True, order=2).H
    old, new = np.array([0, 1, 3]), np.array([6, 7, 10])  # (x0, y0, x1) and (x2, y2, y3): both fix the rigid modes
    K_old = layout.matrix(H, None, old)
    solver.factor(K_old, 0.0, pattern=layout)
    memory = FreeSheetMemory()
    memory.record(layout, old, t, K_old, 0.0)
    changed = t.copy()
    changed.remove_links([0])
    layout.bind(changed.links)
    assert memory.stale(layout, new, changed, solver) is None  # one changed link: the chord's business
    memory.max_links = 0
    stale = memory.stale(layout, new, changed, solver)
    full = DofLayout(n, t.links, True, np.ones((n, b), bool), "full").matrix(H).toarray()
    keep = np.setdiff1d(np.arange(n * b), new)
    rng = np.random.default_rng(4)
    x, y = rng.normal(size=(2, n * b))
    x[new] = y[new] = 0.0
    expected = np.zeros(n * b)
    expected[keep] = np.linalg.solve(full[np.ix_(keep, keep)], x[keep])
    Mx, My = stale.solve(x), stale.solve(y)
    np.testing.assert_allclose(Mx, expected, rtol=1e-8, atol=1e-10 * np.abs(expected).max())
    assert abs(y @ Mx - x @ My) <= 1e-10 * abs(x @ Mx) and x @ Mx > 0
