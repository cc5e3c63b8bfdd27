"""Kept factorisations: the Woodbury-corrected chord solve equals a solve
with the changed matrix; chord steps give the same equilibria as Newton."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse.linalg as spla
from conftest import random_state

import equitissue as et
from equitissue.mechanics.terms import link_terms
from equitissue.solvers.assembly import DofLayout
from equitissue.solvers.factor_memory import FactorMemory
from equitissue.solvers.linsolve import make_solver
from equitissue.solvers.newton import Workspace


def _matrix(tissue, layout, planar, anchor):
    H = link_terms(tissue, planar=planar, twist=True, order=2).H
    return layout.matrix(H, anchor)


@pytest.mark.parametrize("planar", [False, True])
@pytest.mark.parametrize("solver_name", ["cholmod", "superlu"])
def test_chord_solve_equals_solve_with_the_changed_matrix(planar, solver_name):
    pytest.importorskip("sksparse") if solver_name == "cholmod" else None
    t = random_state(14, seed=3)
    if planar:
        t.positions[:, 2] = 0.0
        t = et.Tissue(t.positions, t.links, k1=0.05, k3=1.0)
        t.positions[:, :2] += np.random.default_rng(1).normal(scale=0.05, size=(t.n_particles, 2))
    b = 3 if planar else 6
    n = t.n_particles
    free = np.ones((n, b), bool)
    anchor = np.full((n, b), 5.0)  # keeps every matrix positive definite
    solver = make_solver(solver_name, n * b)
    layout = DofLayout(n, t.links, planar, free, solver.triangle, pattern_links=t.links)
    K = _matrix(t, layout, planar, anchor)
    solver.factor(K, 0.0, pattern=layout)
    memory = FactorMemory()
    memory.record(layout, np.zeros(0, np.int64), t, K, 0.0)

    changed = t.copy()
    changed.remove_links([2, 7])
    changed.k3 = changed.k3.copy()
    changed.k3[4] *= 3.0  # a changed stiffness counts as a changed link
    layout.bind(changed.links)
    chord = memory.chord(layout, np.zeros(0, np.int64), changed, solver, planar, twist=True)
    full = DofLayout(n, changed.links, planar, free, "full")
    K_new = _matrix(changed, full, planar, anchor)
    rhs = np.random.default_rng(2).normal(size=n * b)
    expected = spla.spsolve(K_new.tocsc(), rhs)
    assert np.allclose(chord.solve(rhs), expected, rtol=1e-10, atol=1e-10)
    assert chord.W is not None and chord.W.shape[1] == 3 * (4 if planar else 9)  # 3 changed links

    # a different clamp set or too many changes: the kept factor is not used
    assert memory.chord(layout, np.array([0]), changed, solver, planar, twist=True) is None
    memory.max_links = 2
    assert memory.chord(layout, np.zeros(0, np.int64), changed, solver, planar, twist=True) is None


def test_reused_factor_gives_the_same_equilibria_with_fewer_factorisations():
    sheet = et.random_sheet(300, seed=4)
    loads = et.scenes.uniaxial(sheet, force=2.0 * et.force_unit(sheet))
    first = et.equilibrate(sheet, loads, tol=1e-10, raise_on_failure=True)
    plain, kept = Workspace(reuse_factor=False), Workspace(reuse_factor=True)
    for ws in (plain, kept):
        et.equilibrate(first.tissue, loads, tol=1e-10, workspace=ws)
    state = first.tissue
    counts = {"plain": 0, "kept": 0}
    for link in (5, 40, 100):
        state = state.copy()
        state.remove_links([link])
        a = et.equilibrate(state, loads, tol=1e-10, workspace=plain)
        c = et.equilibrate(state, loads, tol=1e-10, workspace=kept)
        assert a.converged and c.converged and c.residual <= 1e-10
        assert np.abs(a.tissue.positions - c.tissue.positions).max() < 1e-8
        counts["plain"] += a.stats["factorizations"]
        counts["kept"] += c.stats["factorizations"]
        assert c.stats["chord_steps"] > 0
        state = c.tissue
    assert counts["kept"] < counts["plain"]


def test_memory_state_round_trip_refactorises_the_same_matrix():
    t = et.random_sheet(60, seed=1)
    loads = et.scenes.uniaxial(t, force=et.force_unit(t))
    ws = Workspace(reuse_factor=True)
    eq = et.equilibrate(t, loads, workspace=ws)
    state = ws.memory.state()
    assert state and np.array_equal(state["factor_links"], eq.tissue.links)
    fresh = Workspace(reuse_factor=True)
    fresh.memory.restore(state)
    again = eq.tissue.copy()
    again.remove_links([0])
    x = et.equilibrate(again, loads, workspace=ws)
    y = et.equilibrate(again, loads, workspace=fresh)
    assert x.stats["factorizations"] == y.stats["factorizations"]
    assert np.array_equal(x.tissue.positions, y.tissue.positions)


def test_chord_steps_within_one_solve_keep_the_answer():
    """Default equilibrate (kept factor within the solve) equals plain Newton to tolerance, with fewer
    factorisations."""
    sheet = et.random_sheet(500, seed=2)
    loads = et.scenes.uniaxial(sheet, 1.5 * et.force_unit(sheet))
    plain = et.equilibrate(sheet, loads, tol=1e-11, workspace=Workspace(reuse_factor=False))
    kept = et.equilibrate(sheet, loads, tol=1e-11)
    assert plain.converged and kept.converged and kept.residual <= 1e-11
    assert kept.stats["chord_steps"] > 0
    assert kept.stats["factorizations"] < plain.stats["factorizations"]
    assert np.abs(plain.tissue.positions - kept.tissue.positions).max() < 1e-8


def _uniaxial_factor_kept(n, seed, stale):
    """A stretched sheet solved on a Workspace that keeps its last factor; (sheet, loads, result, workspace)."""
    sheet = et.random_sheet(n, seed=seed)
    loads = et.scenes.uniaxial(sheet, force=2.0 * et.force_unit(sheet))
    ws = Workspace(pattern_links=sheet.links, stale_steps=stale)
    first = et.equilibrate(sheet, loads, tol=1e-10, workspace=ws, raise_on_failure=True)
    return sheet, loads, first, ws


def test_stale_factor_preconditions_the_first_step_beyond_the_woodbury_limit():
    """25 removed links (more than ``max_links``): with ``stale_steps`` the kept factor preconditions CG
    for the first Newton step, one factorisation fewer, and the equilibrium is the same."""
    results = {}
    for stale in (False, True):
        _, loads, first, ws = _uniaxial_factor_kept(400, 4, stale)
        changed = first.tissue.copy()
        changed.remove_links(np.arange(0, 400, 16))
        assert ws.memory.valid and 25 > ws.memory.max_links
        results[stale] = et.equilibrate(changed, loads, tol=1e-10, workspace=ws)
    plain, stale = results[False], results[True]
    assert plain.converged and stale.converged and stale.residual <= 1e-10
    assert plain.stats["stale_steps"] == 0
    assert stale.stats["stale_steps"] == 1 and stale.stats["stale_cg_iterations"] > 0
    assert stale.stats["factorizations"] < plain.stats["factorizations"]
    np.testing.assert_allclose(stale.tissue.positions, plain.tissue.positions, atol=1e-8)


def test_stale_factor_is_not_used_within_the_woodbury_limit():
    _, loads, first, ws = _uniaxial_factor_kept(300, 5, True)
    changed = first.tissue.copy()
    changed.remove_links([3, 50])
    eq = et.equilibrate(changed, loads, tol=1e-10, workspace=ws)
    assert eq.converged and eq.stats["stale_steps"] == 0 and eq.stats["chord_steps"] > 0


def test_stale_step_declines_a_singular_preconditioner(monkeypatch):
    """A preconditioner that cannot solve (e.g. a singular pin block) leaves the step to a factorisation."""
    from equitissue.solvers.factor_memory import Chord

    def singular(self, rhs):
        raise np.linalg.LinAlgError("singular pin block")

    _, loads, first, ws = _uniaxial_factor_kept(300, 6, True)
    changed = first.tissue.copy()
    changed.remove_links(np.arange(0, 300, 12))
    monkeypatch.setattr(Chord, "solve", singular)
    eq = et.equilibrate(changed, loads, tol=1e-10, workspace=ws)
    assert eq.converged and eq.stats["stale_steps"] == 0 and eq.stats["factorizations"] > 0
