"""Property-based tests (hypothesis) of the model's invariances."""

from __future__ import annotations

import numpy as np
from conftest import random_state
from hypothesis import given, settings
from hypothesis import strategies as st

import equitissue as et
from equitissue.mechanics.geometry import expmap

seeds = st.integers(0, 10_000)
SETTINGS = settings(max_examples=15, deadline=None)


def _rigid(rng):
    return expmap(rng.normal(size=3) * 2.0), rng.normal(size=3) * 5.0


@SETTINGS
@given(seeds)
def test_rigid_motion_changes_nothing_physical(seed):
    """Rotating and translating a whole stressed tissue rotates its forces and
    torques and leaves the energy unchanged."""
    t = random_state(8, seed=seed % 50)
    Q, shift = _rigid(np.random.default_rng(seed))
    moved = t.copy()
    moved.positions = t.positions @ Q.T + shift
    moved.orientations = Q @ t.orientations
    F, M = et.forces(t)
    F2, M2 = et.forces(moved)
    scale = 1 + np.abs(F).max() + np.abs(M).max()
    np.testing.assert_allclose(F2, F @ Q.T, atol=1e-11 * scale)
    np.testing.assert_allclose(M2, M @ Q.T, atol=1e-11 * scale)
    assert abs(et.energy(moved) - et.energy(t)) <= 1e-11 * (1 + abs(et.energy(t)))


@SETTINGS
@given(seeds)
def test_rigid_motion_of_an_equilibrium_problem(seed):
    """A clamped, prestressed sheet moved rigidly (anchors moved with it)
    reaches the rigidly moved equilibrium."""
    rng = np.random.default_rng(seed)
    t = et.random_sheet(40, seed=seed % 7, k1=0.1, k2=0.1)
    t.rest_length = t.rest_length * rng.uniform(0.95, 1.05, t.n_links)
    loads = et.scenes.clamp(t)
    Q, shift = _rigid(rng)
    moved = t.copy()
    moved.positions = t.positions @ Q.T + shift
    moved.orientations = Q @ t.orientations
    held = np.flatnonzero(loads.anchor_stiffness)  # the same particles, anchored where they now are
    moved_loads = et.Loads(moved).anchor(held, float(loads.anchor_stiffness[held[0]]))
    a = et.equilibrate(t, loads, tol=1e-11)
    b = et.equilibrate(moved, moved_loads, tol=1e-11)
    assert a.converged and b.converged
    np.testing.assert_allclose(b.tissue.positions, a.tissue.positions @ Q.T + shift, atol=1e-8)


@SETTINGS
@given(seeds)
def test_relabelling_particles_permutes_the_answer(seed):
    rng = np.random.default_rng(seed)
    t = et.random_sheet(50, seed=seed % 11, k1=0.05, k2=0.05)
    loads = et.scenes.shear(t, et.force_unit(t))
    perm = rng.permutation(t.n_particles)
    inv = np.argsort(perm)
    relabelled = et.Tissue(t.positions[perm], inv[t.links], k1=0.05, k2=0.05)
    relabelled_loads = et.scenes.shear(relabelled, et.force_unit(relabelled))
    a = et.equilibrate(t, loads, tol=1e-11)
    b = et.equilibrate(relabelled, relabelled_loads, tol=1e-11)
    assert a.converged and b.converged
    # the free x-translation of the sheared sample is pinned differently: compare shapes
    pa = a.tissue.positions - a.tissue.positions.mean(0)
    pb = b.tissue.positions[inv] - b.tissue.positions.mean(0)
    np.testing.assert_allclose(pb, pa, atol=1e-8)
    np.testing.assert_allclose(b.reactions[inv], a.reactions, atol=1e-9)


@SETTINGS
@given(seeds, st.floats(1e-3, 1e3))
def test_scaling_stiffnesses_scales_forces(seed, c):
    t = random_state(8, seed=seed % 50)
    scaled = t.copy()
    scaled.k1, scaled.k2, scaled.k3 = c * t.k1, c * t.k2, c * t.k3
    F, M = et.forces(t)
    F2, M2 = et.forces(scaled)
    np.testing.assert_allclose(F2, c * F, rtol=1e-12, atol=1e-14 * c)
    np.testing.assert_allclose(M2, c * M, rtol=1e-12, atol=1e-14 * c)


@SETTINGS
@given(seeds, st.floats(0.1, 10))
def test_scaling_stiffnesses_and_loads_keeps_the_equilibrium(seed, c):
    t = et.random_sheet(40, seed=seed % 7, k1=0.05, k2=0.05)
    loads = et.scenes.uniaxial(t, et.force_unit(t))
    scaled = et.Tissue(t.positions, t.links, k1=0.05 * c, k2=0.05 * c, k3=c)
    a = et.equilibrate(t, loads, tol=1e-11)
    b = et.equilibrate(scaled, et.scenes.uniaxial(scaled, et.force_unit(scaled)), tol=1e-11 * c)
    assert a.converged and b.converged
    pa = a.tissue.positions - a.tissue.positions.mean(0)
    pb = b.tissue.positions - b.tissue.positions.mean(0)
    np.testing.assert_allclose(pb, pa, atol=1e-8)
