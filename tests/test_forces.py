"""Paper-form forces: conservation laws and invariances."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import random_state

import equitissue as et
from equitissue import energy, forces, link_energies
from equitissue.mechanics.geometry import cross, expmap, hat


def test_momentum_conservation(state3d):
    """Internal forces sum to zero and carry no net torque (sum r x F + M = 0)."""
    F, M = forces(state3d)
    scale = np.abs(F).max() + np.abs(M).max()
    assert scale > 1e-2  # the state really is stressed
    np.testing.assert_allclose(F.sum(axis=0), 0, atol=1e-12 * scale)
    np.testing.assert_allclose((np.cross(state3d.positions, F) + M).sum(axis=0), 0, atol=1e-12 * scale)


def test_rigid_motion_invariance(state3d):
    rng = np.random.default_rng(5)
    Q = expmap(rng.normal(size=3))
    shift = rng.normal(size=3)
    moved = state3d.copy()
    moved.positions = state3d.positions @ Q.T + shift
    moved.orientations = Q @ state3d.orientations
    np.testing.assert_allclose(energy(moved), energy(state3d), rtol=1e-12)
    F, M = forces(state3d)
    F2, M2 = forces(moved)
    np.testing.assert_allclose(F2, F @ Q.T, atol=1e-12)
    np.testing.assert_allclose(M2, M @ Q.T, atol=1e-12)


def test_energy_gradient_matches_forces_by_finite_differences():
    """-dE/dr = F and -dE/dtheta = M, checked numerically (the symbolic proof
    lives in derivations/)."""
    t = random_state(6, seed=3)
    F, M = forces(t)
    h = 1e-6
    for i in range(t.n_particles):
        for k in range(3):
            tp, tm = t.copy(), t.copy()
            tp.positions[i, k] += h
            tm.positions[i, k] -= h
            assert abs(-(energy(tp) - energy(tm)) / (2 * h) - F[i, k]) < 1e-7
            w = np.zeros(3)
            w[k] = h
            tp, tm = t.copy(), t.copy()
            tp.orientations[i] = expmap(w) @ t.orientations[i]
            tm.orientations[i] = expmap(-w) @ t.orientations[i]
            assert abs(-(energy(tp) - energy(tm)) / (2 * h) - M[i, k]) < 1e-7


def test_link_energies_nonnegative_and_zero_at_rest(state3d):
    assert (link_energies(state3d) >= -1e-15).all()
    rest = random_state(8, seed=1)
    from equitissue import Tissue

    fresh = Tissue(rest.positions, rest.links)
    assert np.abs(link_energies(fresh)).max() < 1e-14


def test_reference_twist_rule_changes_torques_not_forces(state3d):
    """The authors' code's twist torque (normals projected perpendicular to the link) against ours.

    Measured on this state (k2 = 0.3, general normals): per-particle torques differ by 0.39 (median,
    up to 0.73) for |M| = 1.24 (median); forces agree to rounding (the twist torques cancel in M_A + M_B).
    """
    from equitissue.mechanics import paper_form

    F, M = forces(state3d)
    F_ref, M_ref = paper_form.forces(state3d, twist_rule="reference")
    np.testing.assert_allclose(F_ref, F, atol=1e-12)
    diff = np.median(np.linalg.norm(M_ref - M, axis=1))
    assert diff > 0.1 * np.median(np.linalg.norm(M, axis=1))
    no_twist = state3d.copy()
    no_twist.k2 = np.zeros(no_twist.n_links)
    np.testing.assert_allclose(paper_form.forces(no_twist, twist_rule="reference")[1], forces(no_twist)[1],
                               atol=1e-12)  # only the twist term differs


def test_planar_paper_form_equals_the_general_one_and_is_used_only_in_the_plane():
    from equitissue.mechanics import paper_form as pf
    sheet = et.random_sheet(80, seed=4, k1=0.1, k2=0.05)
    bent = sheet.copy()
    rng = np.random.default_rng(1)
    bent.positions[:, :2] += 0.1 * rng.standard_normal((80, 2))
    turn = np.zeros((80, 3))
    turn[:, 2] = 0.3 * rng.standard_normal(80)
    bent.orientations = expmap(turn) @ bent.orientations
    bent.rest_length = bent.rest_length * rng.uniform(0.9, 1.1, bent.n_links)
    assert pf._exactly_planar(bent)
    general = pf._exactly_planar
    try:
        pf._exactly_planar = lambda tissue: False
        reference = pf.link_forces(bent)
    finally:
        pf._exactly_planar = general
    for ours, theirs in zip(pf.link_forces(bent), reference, strict=True):
        np.testing.assert_allclose(ours, theirs, rtol=0, atol=1e-15)
    assert np.abs(reference[0]).max() > 1e-3 and np.abs(reference[1][:, 2]).max() > 1e-3  # loaded, bent
    lifted = bent.copy()
    lifted.positions[3, 2] = 1e-14
    assert not pf._exactly_planar(lifted)
    with pytest.raises(ValueError, match="twist_rule"):
        pf.link_forces(bent, twist_rule="bogus")


def test_fast_cross_and_hat_give_numpys_bits():
    # the force law's cross products and the rotation matrices bit for bit as numpy.cross forms them,
    # so trajectories and fingerprints do not depend on which one a kernel calls
    rng = np.random.default_rng(5)
    for shape_a, shape_b in [((64, 3), (64, 3)), ((3,), (9, 3)), ((4, 1, 3), (1, 6, 3))]:
        a = rng.normal(size=shape_a) * 10.0 ** rng.uniform(-9, 9, size=shape_a)
        b = rng.normal(size=shape_b)
        assert cross(a, b).tobytes() == np.cross(a, b).tobytes()
    v = rng.normal(size=(20, 3))
    v[::4] = 0.0
    w = rng.normal(size=(20, 3))
    K = hat(v)
    assert np.array_equal(K, -np.swapaxes(K, -1, -2))  # antisymmetric
    np.testing.assert_allclose((K @ w[..., None])[..., 0], np.cross(v, w), rtol=0, atol=1e-15)
    x, y, z, o = v[:, 0], v[:, 1], v[:, 2], np.zeros(20)
    stacked = np.stack([np.stack([o, -z, y], -1), np.stack([z, o, -x], -1), np.stack([-y, x, o], -1)], -2)
    assert K.tobytes() == stacked.tobytes()  # signed zeros included


def _walk(law, state, loads, steps=4, h=0.05):
    """Explicit steps along the law's forces; at each state the law's and ``forces``' bytes."""
    pairs = []
    for _ in range(steps):
        F, M = law(state)
        pairs.append(((F.tobytes(), M.tobytes()), tuple(a.tobytes() for a in forces(state, loads))))
        state.positions = state.positions + h * F
        state.orientations = expmap(h * M) @ state.orientations
    return pairs


@pytest.mark.parametrize("scene", ["planar", "lifted_by_loads", "anchored_off_plane", "spatial"])
def test_force_law_gives_the_bits_of_forces_along_a_relaxation(scene, state3d):
    # RK4 evaluates force_law's function (the checks and the planarity test made once); it must be forces
    from equitissue.mechanics import paper_form as pf
    sheet = et.random_sheet(60, seed=2, k1=0.05, k2=0.05)
    loads = et.scenes.uniaxial(sheet, force=0.5 * et.force_unit(sheet))
    if scene == "lifted_by_loads":  # planar at the start, out of the plane after the first step
        loads = et.Loads(sheet, forces=loads.forces + np.array([0.0, 0.0, 1e-3]))
    elif scene == "anchored_off_plane":
        lift = np.zeros((60, 3))
        lift[:, 2] = np.random.default_rng(3).uniform(0.0, 0.2, 60)
        loads = et.Loads(sheet, anchor_stiffness=np.full(60, 0.1), anchor_points=sheet.positions + lift)
    elif scene == "spatial":
        sheet, loads = state3d.copy(), None
    state = sheet.copy()
    pairs = _walk(pf.force_law(loads), state, loads)
    assert all(ours == theirs for ours, theirs in pairs)
    assert pf._exactly_planar(state) == (scene == "planar")


def test_rk4_trajectory_is_that_of_forces_at_every_stage():
    from equitissue.mechanics import paper_form as pf
    from equitissue.solvers import relax
    sheet = et.random_sheet(60, seed=2, k1=0.05, k2=0.05)
    loads = et.scenes.uniaxial(sheet, force=et.force_unit(sheet))
    ours = relax.rk4(sheet, loads, tol=1e-30, max_steps=50)
    plain = relax.force_law
    try:
        relax.force_law = lambda loads, twist_rule: (lambda state: pf.forces(state, loads, twist_rule=twist_rule))
        theirs = relax.rk4(sheet, loads, tol=1e-30, max_steps=50)
    finally:
        relax.force_law = plain
    assert ours.tissue.positions.tobytes() == theirs.tissue.positions.tobytes()
    assert ours.tissue.orientations.tobytes() == theirs.tissue.orientations.tobytes()
    assert np.array_equal(ours.history, theirs.history) and ours.residual > 0
