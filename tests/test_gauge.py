"""The rigid-motion gauge: results carry no arbitrary rigid motion (zero modes of Pi)."""

from __future__ import annotations

import numpy as np
import pytest

import equitissue as et
from equitissue.mechanics.geometry import expmap


@pytest.fixture(scope="module")
def soft_sheet():
    return et.random_sheet(300, seed=2, k1=0.05, k2=0.05)


def test_planar_and_full_solves_agree_without_alignment(soft_sheet):
    loads = et.scenes.uniaxial(soft_sheet, force=et.force_unit(soft_sheet))
    planar = et.equilibrate(soft_sheet, loads, tol=1e-10)
    full = et.equilibrate(soft_sheet, loads, tol=1e-10, planar=False)
    assert planar.converged and full.converged and planar.planar and not full.planar
    assert np.abs(planar.tissue.positions - full.tissue.positions).max() < 1e-8  # 2e-12 measured
    for r in (planar, full):  # symmetric tension: no net translation of the free sheet
        assert np.abs((r.tissue.positions - soft_sheet.positions).mean(axis=0)).max() < 1e-12


def test_newton_and_rk4_agree_without_alignment():
    sheet = et.random_sheet(60, seed=1, k1=0.05, k2=0.05)
    loads = et.scenes.uniaxial(sheet, force=et.force_unit(sheet))
    newton = et.equilibrate(sheet, loads, tol=1e-11)
    rk4 = et.equilibrate(sheet, loads, method="rk4", tol=1e-9)
    assert newton.converged and rk4.converged
    # RK4 stops at |F| <= 1e-9; the softest mode of this sheet turns that into ~1e-7 of position
    assert np.abs(newton.tissue.positions - rk4.tissue.positions).max() < 1e-6


def test_an_unloaded_rigid_motion_is_removed_exactly(soft_sheet):
    moved = soft_sheet.copy()
    Q = expmap(np.array([0.1, -0.2, 0.3]))
    moved.positions = (moved.positions - 5.0) @ Q.T + [1.0, 2.0, 3.0]
    moved.orientations = Q @ moved.orientations
    back = et.remove_rigid_motion(soft_sheet, moved)
    assert np.abs(back.positions - soft_sheet.positions).max() < 1e-12
    assert np.abs(back.orientations - soft_sheet.orientations).max() < 1e-12


def test_rotations_the_loads_stiffen_and_held_samples_are_left_alone(soft_sheet):
    loads = et.scenes.uniaxial(soft_sheet, force=et.force_unit(soft_sheet))
    turned = soft_sheet.copy()
    Q = expmap(np.array([0.0, 0.0, 0.05]))  # about z: works against the x forces
    turned.positions = turned.positions @ Q.T + [0.5, 0.0, 0.0]
    out = et.remove_rigid_motion(soft_sheet, turned, loads)
    np.testing.assert_allclose((out.positions - soft_sheet.positions).mean(axis=0), 0.0, atol=1e-12)
    assert np.abs(out.positions - (turned.positions - [0.5, 0.0, 0.0])).max() > 1e-3  # rotation kept
    clamp = et.scenes.clamp(soft_sheet)
    shifted = soft_sheet.copy()
    shifted.positions = shifted.positions + 0.3
    assert np.array_equal(et.remove_rigid_motion(soft_sheet, shifted, clamp).positions, shifted.positions)


def test_gauge_false_keeps_the_solver_output(soft_sheet):
    loads = et.scenes.uniaxial(soft_sheet, force=et.force_unit(soft_sheet))
    raw = et.equilibrate(soft_sheet, loads, planar=False, gauge=False)
    gauged = et.equilibrate(soft_sheet, loads, planar=False)
    assert np.abs(raw.tissue.positions - gauged.tissue.positions).max() > 1e-3  # Newton pins somewhere
    np.testing.assert_allclose(et.remove_rigid_motion(soft_sheet, raw.tissue, loads).positions,
                               gauged.tissue.positions, atol=1e-10)


def test_load_stepping_is_gauged_against_the_original_start(soft_sheet):
    loads = et.scenes.uniaxial(soft_sheet, force=et.force_unit(soft_sheet))
    stepped = et.equilibrate(soft_sheet, loads, continuation=True)
    direct = et.equilibrate(soft_sheet, loads, continuation=False)
    assert stepped.stats["load_steps"] > 1
    assert np.abs(stepped.tissue.positions - direct.tissue.positions).max() < 1e-8


def test_rk4_with_the_reference_twist_rule_converges_and_differs_in_torque_only():
    base = et.random_sheet(16, seed=3)
    t = et.Tissue(base.positions, base.links, k1=0.05, k2=0.3, normal_rule="reference")  # normals u x e_z
    loads = et.scenes.uniaxial(t, force=0.5 * et.force_unit(t))
    reference = et.equilibrate(t, loads, method="rk4", tol=1e-7, twist_rule="reference")
    assert reference.converged, reference.message
    F, M = et.forces(reference.tissue, loads, twist_rule="reference")
    assert np.abs(M).max() <= 1e-7 and np.abs(F).max() <= 1e-7
    # an equilibrium of one rule is not one of the other: the torques differ, the forces agree
    F_e, M_e = et.forces(reference.tissue, loads)
    assert np.abs(M_e).max() > 1e-5 and np.abs(F_e - F).max() <= 1e-12


def test_a_large_planar_turn_is_removed_exactly_and_reads_as_the_general_rotation(soft_sheet):
    from equitissue.solvers.gauge import _displacement
    turned = soft_sheet.copy()
    Q = expmap(np.array([0.0, 0.0, 2.5]))  # beyond pi/2: the planar turn is read by atan2
    turned.positions = turned.positions @ Q.T + [3.0, -1.0, 0.0]
    turned.orientations = Q @ turned.orientations
    every = np.arange(soft_sheet.n_particles)
    planar = _displacement(soft_sheet, turned, every, True).reshape(-1, 3)
    full = _displacement(soft_sheet, turned, every, False).reshape(-1, 6)
    np.testing.assert_allclose(planar[:, 2], full[:, 5], atol=1e-13)
    np.testing.assert_allclose(planar[:, 2], 2.5, atol=1e-13)
    back = et.remove_rigid_motion(soft_sheet, turned)
    assert np.abs(back.positions - soft_sheet.positions).max() < 1e-12


def test_the_planar_sweeps_agree_with_the_general_ones(soft_sheet):
    # a turn plus a displacement that is not rigid: several sweeps, each undone by its own turn
    rng = np.random.default_rng(7)
    moved = soft_sheet.copy()
    Q = expmap(np.array([0.0, 0.0, 0.4]))
    moved.positions = (moved.positions + 0.2 * rng.standard_normal(moved.positions.shape) * [1, 1, 0]) @ Q.T + 2.0
    moved.positions[:, 2] = 0.0
    turns = expmap(np.outer(0.4 + 0.1 * rng.standard_normal(soft_sheet.n_particles), [0.0, 0.0, 1.0]))
    moved.orientations = turns @ moved.orientations
    planar = et.remove_rigid_motion(soft_sheet, moved, planar=True)
    general = et.remove_rigid_motion(soft_sheet, moved, planar=False)
    assert np.abs(planar.positions - general.positions).max() < 1e-12
    assert np.abs(planar.orientations - general.orientations).max() < 1e-12
    assert np.abs(planar.positions - moved.positions).max() > 1.0  # the turn and shift were removed
    np.testing.assert_allclose((planar.positions - soft_sheet.positions).mean(axis=0), 0.0, atol=1e-12)


def test_a_free_component_is_gauged_and_an_anchored_one_left_alone():
    a, b = et.random_sheet(40, seed=3), et.random_sheet(40, seed=4)
    both = et.Tissue(np.vstack([a.positions, b.positions + [30.0, 0.0, 0.0]]), np.vstack([a.links, b.links + 40]))
    anchored = et.Loads(both).anchor(np.arange(40, 80), 1.0)
    moved = both.copy()
    moved.positions = moved.positions + [0.2, -0.1, 0.0]
    for loads in (None, anchored):
        out = et.remove_rigid_motion(both, moved, loads)
        assert np.abs(out.positions[:40] - both.positions[:40]).max() < 1e-13  # free: shift removed
        shift = 0.0 if loads is None else 0.2
        np.testing.assert_allclose(out.positions[40:, 0] - both.positions[40:, 0], shift, atol=1e-13)


@pytest.mark.parametrize("planar", [True, False])
def test_pin_pivots_are_as_well_conditioned_as_lapacks(planar):
    import scipy.linalg

    from equitissue.solvers.dofs import _pivots, rigid_modes
    rng = np.random.default_rng(5)
    for n in (3, 40, 2000):
        pos = rng.uniform(0, 10, (n, 3)) * ([1, 1, 0] if planar else 1)
        V = rigid_modes(pos, planar).reshape(-1, 3 if planar else 6)
        k = V.shape[1]
        ours = _pivots(V, k)
        _, _, lapack = scipy.linalg.qr(V.T, mode="economic", pivoting=True)
        assert len(set(ours.tolist())) == k and ours[0] == lapack[0]
        assert np.linalg.cond(V[ours]) <= 2 * np.linalg.cond(V[lapack[:k]])
