"""Newton equilibria: against the RK4 reference, convergence rate, planar
reduction, linear-solver agreement, reactions, zero modes, bad input."""

from __future__ import annotations

import numpy as np
import pytest

import equitissue as et
from equitissue import scenes
from equitissue.build import random_sheet, triangular_sheet
from equitissue.solvers.linsolve import available_solvers

HAVE_CHOLMOD = available_solvers()["cholmod"] is None


def sheet(n=60, seed=1, k1=0.1, k2=0.1):
    return random_sheet(n, seed=seed, k1=k1, k2=k2)


def bent_sheet(n=50, seed=2, k=0.1):
    """A sheet lifted out of plane (not planar: exercises the 6N path)."""
    t = sheet(n, seed)
    x = t.positions[:, 0]
    t.positions = t.positions.copy()
    t.positions[:, 2] = 0.05 * (x - x.mean()) ** 2 / np.ptp(x)
    return et.Tissue(t.positions, t.links, k1=k, k2=k)


def shape_difference(P, Q):
    """Max position difference after the best rigid alignment of Q onto P
    (Kabsch): free samples may settle at different rigid motions."""
    p, q = P - P.mean(0), Q - Q.mean(0)
    U, _, Vt = np.linalg.svd(q.T @ p)
    D = np.diag([1, 1, np.sign(np.linalg.det(U @ Vt))])
    return np.abs(q @ (U @ D @ Vt) - p).max()


def max_force(result, loads):
    F, M = et.forces(result.tissue, loads)
    return max(np.linalg.norm(F, axis=1).max(), np.linalg.norm(M, axis=1).max())


SCENES = {
    "uniaxial": lambda t: scenes.uniaxial(t, 0.5 * et.force_unit(t)),
    "shear": lambda t: scenes.shear(t, 0.5 * et.force_unit(t)),
    "bending": lambda t: scenes.plate_bending(t, 0.02 * et.force_unit(t)),
    "clamp": None,
}


def clamp_scene(t):
    """Stretch, then clamp the stretched state (the paper's Fig. 5 set-up)."""
    stretched = et.equilibrate(t, scenes.uniaxial(t, 0.5 * et.force_unit(t)), raise_on_failure=True).tissue
    return stretched, scenes.clamp(stretched)


@pytest.mark.parametrize("name", ["uniaxial", "shear", "bending", "clamp"])
@pytest.mark.parametrize("spatial", [False, True])
def test_newton_matches_rk4(name, spatial):
    t = bent_sheet(30, seed=3, k=0.3) if spatial else sheet(30, seed=3, k1=0.3, k2=0.3)
    if name == "clamp":
        t, loads = clamp_scene(t)
        # perturb so there is something to relax
        t = et.Tissue(t.positions, t.links, k1=0.3, k2=0.3, rest_length=t.rest_length * 1.05)
        loads = scenes.clamp(t)
    else:
        loads = SCENES[name](t)
    newton = et.equilibrate(t, loads, tol=1e-11)
    rk4 = et.equilibrate(t, loads, method="rk4", tol=1e-9, max_steps=400_000)
    assert newton.converged and rk4.converged, (newton.message, rk4.message)
    assert newton.planar == (not spatial and name != "bending")
    dx = np.abs(newton.tissue.positions - rk4.tissue.positions).max()
    if name in ("uniaxial", "shear"):  # free samples: equal up to a rigid motion
        dx = shape_difference(newton.tissue.positions, rk4.tissue.positions)
    assert dx < 1e-6
    assert max_force(newton, loads) <= 1e-11
    assert newton.iterations < 30
    assert not np.array_equal(newton.tissue.positions, t.positions)


def test_quadratic_convergence_1100():
    t = random_sheet(1100, seed=0, k1=0.01, k2=0.01)
    res = et.equilibrate(t, scenes.uniaxial(t, et.force_unit(t)), tol=1e-12,
                         workspace=et.Workspace(reuse_factor=False))  # plain Newton: a factorisation per step
    assert res.converged
    h = res.history
    assert h[-1] <= 1e-12
    # last steps: e_{k+1} <= C e_k^2 with a moderate C, while e_k is small
    ratios = [h[k + 1] / h[k] ** 2 for k in range(len(h) - 1) if h[k] < 1e-2 and h[k + 1] > 1e-12]
    assert ratios, h
    assert max(ratios) < 1e3, h


def test_planar_reduction_equals_full_solve():
    t = sheet(80, seed=4)
    loads = scenes.uniaxial(t, et.force_unit(t))
    planar = et.equilibrate(t, loads, tol=1e-12)
    full = et.equilibrate(t, loads, tol=1e-12, planar=False)
    assert planar.planar and not full.planar
    assert planar.dofs < full.dofs
    assert planar.converged and full.converged
    assert np.abs(full.tissue.positions[:, 2]).max() < 1e-12  # the 6N solve stays planar
    cp = planar.tissue.positions - planar.tissue.positions.mean(0)
    cf = full.tissue.positions - full.tissue.positions.mean(0)
    np.testing.assert_allclose(cp, cf, atol=1e-10)
    np.testing.assert_allclose(planar.tissue.orientations, full.tissue.orientations, atol=1e-10)


@pytest.mark.parametrize("spatial", [False, True])
def test_linear_solvers_agree(spatial):
    t = bent_sheet(60, seed=5) if spatial else sheet(60, seed=5)
    loads = scenes.plate_bending(t, 0.05 * et.force_unit(t)) if spatial else scenes.shear(t, et.force_unit(t))
    solvers = ["superlu", "amg"] + (["cholmod"] if HAVE_CHOLMOD else [])
    results = {s: et.equilibrate(t, loads, tol=1e-11, linear_solver=s) for s in solvers}
    for s, r in results.items():
        assert r.converged, (s, r.message)
        assert r.linear_solver == s
    ref = results[solvers[0]].tissue.positions
    for s in solvers[1:]:
        np.testing.assert_allclose(results[s].tissue.positions, ref, atol=1e-9)


@pytest.mark.parametrize("scene", ["shear", "bending", "clamp"])
def test_reactions_balance_external_forces(scene):
    t = bent_sheet(50, seed=6) if scene == "bending" else sheet(50, seed=6)
    if scene == "clamp":
        t, loads = clamp_scene(t)
        t = et.Tissue(t.positions, t.links, k1=0.1, k2=0.1, rest_length=t.rest_length * 0.97)
        loads = scenes.clamp(t)
    else:
        loads = SCENES[scene](t)
    r = et.equilibrate(t, loads, tol=1e-11)
    assert r.converged
    total = loads.forces.sum(axis=0) + r.reactions.sum(axis=0)
    assert np.abs(r.reactions).max() > 1e-3  # the supports really carry load
    np.testing.assert_allclose(total, 0, atol=1e-9)
    # reactions vanish on unconstrained, unanchored particles
    held = ~loads.free_translation.all(axis=1) | (loads.anchor_stiffness > 0)
    assert np.abs(r.reactions[~held]).max() == 0


def test_clamp_holds_the_stretch():
    t = sheet(60, seed=7)
    stretched, loads = clamp_scene(t)
    r = et.equilibrate(stretched, loads)
    # the springs take over the load with a small extra stretch F/k0: few iterations
    assert r.converged and r.iterations <= 4
    # the clamps now carry the former external forces: close to F per side,
    # slightly less because the springs give by F/k0
    F = 0.5 * et.force_unit(t)
    low, high = scenes.stripes(stretched, "x")
    right, left = r.reactions[high, 0].sum(), r.reactions[low, 0].sum()
    assert 0.85 * F < right < F and abs(left + right) < 1e-9


def test_input_not_modified_and_result_fields():
    t = sheet(40)
    snapshot = t.positions.copy()
    loads = scenes.uniaxial(t, et.force_unit(t))
    r = et.equilibrate(t, loads)
    np.testing.assert_array_equal(t.positions, snapshot)
    assert r.converged and r.reason is et.Reason.CONVERGED_RESIDUAL
    assert r.residual <= 1e-10 and len(r.history) == r.iterations + 1
    assert r.reactions.shape == (t.n_particles, 3) and r.dofs == 3 * t.n_particles - 2
    assert {"kernels", "assembly", "factorization", "solve"} <= set(r.timings)
    assert r.wall_time > 0 and "converged" in r.summary()


def test_no_equilibrium_for_net_force_on_free_body():
    t = sheet(40)
    loads = et.Loads(t).add_force([0, 1], [1.0, 0, 0])
    with pytest.raises(et.NoEquilibriumError, match="net external force"):
        et.equilibrate(t, loads)


def test_unconverged_is_reported_and_can_raise():
    t = sheet(60)
    loads = scenes.uniaxial(t, 2 * et.force_unit(t))
    r = et.equilibrate(t, loads, max_iter=1)
    assert not r.converged and r.reason is et.Reason.DIVERGED_MAX_ITER and r.residual > 1e-10
    with pytest.raises(et.ConvergenceError) as err:
        et.equilibrate(t, loads, max_iter=1, raise_on_failure=True)
    assert err.value.result.reason is et.Reason.DIVERGED_MAX_ITER


def test_zero_modes_without_pinning():
    """Isolated particles, disconnected components and a free sheet all converge."""
    a = triangular_sheet(5, 4, k1=0.1, k2=0.1)
    b_pos = a.positions + np.array([20.0, 0, 0])
    pos = np.concatenate([a.positions, b_pos, [[50.0, 50.0, 0.0]]])
    links = np.concatenate([a.links, a.links + a.n_particles])
    t = et.Tissue(pos, links, k1=0.1, k2=0.1)
    t.rest_length = t.rest_length * 1.1  # internal prestress, no external load
    r = et.equilibrate(t)
    assert r.converged, r.message
    np.testing.assert_allclose(r.tissue.positions[-1], [50, 50, 0])


def test_bad_loads_raise_clear_errors():
    t = sheet(30)
    with pytest.raises(et.InvalidLoadsError, match="forces"):
        et.Loads(t, forces=np.zeros((3, 3)))
    with pytest.raises(et.InvalidLoadsError, match=r"forces\[4\]"):
        f = np.zeros((t.n_particles, 3))
        f[4, 1] = np.nan
        et.Loads(t, forces=f)
    with pytest.raises(et.InvalidLoadsError, match="particle 999 does not exist"):
        et.Loads(t).fix([1, 999])
    other = sheet(31)
    with pytest.raises(et.InvalidLoadsError, match="built for"):
        et.equilibrate(other, et.Loads(t))


def test_workspace_reuses_pattern_across_link_edits():
    """With a pattern over a superset of links, the symbolic factorisation
    survives link removal and insertion, and the answers equal fresh solves."""
    t = sheet(80, seed=8, k1=0.05, k2=0.05)
    loads = scenes.clamp(t)
    t.rest_length = t.rest_length * 1.02
    ws = et.Workspace(pattern_links=t.links.copy())
    first = et.equilibrate(t, loads, workspace=ws)
    edited = first.tissue.copy()
    removed = edited.links[5].copy()
    edited.remove_links([5])
    again = et.equilibrate(edited, loads, workspace=ws)
    fresh = et.equilibrate(edited, loads)
    assert again.converged and fresh.converged
    np.testing.assert_allclose(again.tissue.positions, fresh.tissue.positions, atol=1e-10)
    edited = again.tissue.copy()
    edited.add_links([removed])
    third = et.equilibrate(edited, loads, workspace=ws)
    assert third.converged and ws.builds == 1 and ws.reuses == 5  # 2 later solves + 3 stability checks
    if HAVE_CHOLMOD:
        assert ws.solver.analyses == 1
    assert third.iterations <= 3  # warm start after a single-link change
