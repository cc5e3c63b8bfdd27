"""Corotational position updates (solvers/corotation.py): second order, exact for rigid turns, used by Newton."""

import numpy as np
import pytest

import equitissue as et
from equitissue.mechanics.geometry import expmap, rotate
from equitissue.solvers.corotation import Corotation


@pytest.fixture(scope="module")
def sheet():
    return et.random_sheet(200, seed=4, k1=0.01, k2=0.01)


def _free(t, p=3):
    return np.ones((t.n_particles, p), dtype=bool)


def test_rotate_matches_the_exponential_map():
    rng = np.random.default_rng(0)
    w = rng.normal(size=(50, 3)) * np.r_[np.full(25, 2.0), np.full(25, 1e-6)][:, None]
    v = rng.normal(size=(50, 3))
    np.testing.assert_allclose(rotate(w, v), np.einsum("lij,lj->li", expmap(w), v), atol=1e-13)


def test_a_rigid_turn_keeps_every_link(sheet):
    """A linearised rigid rotation of the whole sheet becomes the exact rotation of every link."""
    x = sheet.positions
    omega = np.array([0.3, -0.5, 0.2])  # 0.62 rad
    step = np.hstack([np.cross(omega, x), np.tile(omega, (sheet.n_particles, 1))])
    co = Corotation(sheet.links, sheet.n_particles, _free(sheet), planar=False)
    w = co.link_rotations(step, 1.0)
    new = x + step[:, :3] + co.correction(x, step[:, :3], w)
    e_new = co.vectors(new)
    e_turned = rotate(np.tile(omega, (sheet.n_links, 1)), co.vectors(x))
    np.testing.assert_allclose(e_new, e_turned, atol=1e-7)
    assert np.abs(co.vectors(x + step[:, :3]) - e_turned).max() > 0.1  # the linear step would shear them


def test_the_correction_is_second_order(sheet):
    """Same tangent as the linear step: halving a step quarters the correction."""
    rng = np.random.default_rng(1)
    step = rng.normal(size=(sheet.n_particles, 6)) * 0.05
    co = Corotation(sheet.links, sheet.n_particles, _free(sheet), planar=False)
    sizes = []
    for a in (1.0, 0.5, 0.25):
        w = co.link_rotations(step, a)
        sizes.append(np.abs(co.correction(sheet.positions, a * step[:, :3], w)).max())
    assert sizes[0] / sizes[1] == pytest.approx(4.0, rel=0.05)
    assert sizes[1] / sizes[2] == pytest.approx(4.0, rel=0.05)


def test_fixed_coordinates_are_held(sheet):
    free = _free(sheet)
    held = np.arange(0, sheet.n_particles, 5)
    free[held] = False
    rng = np.random.default_rng(2)
    step = rng.normal(size=(sheet.n_particles, 6)) * 0.2
    step[held, :3] = 0.0
    co = Corotation(sheet.links, sheet.n_particles, free, planar=False)
    c = co.correction(sheet.positions, step[:, :3], co.link_rotations(step, 1.0))
    assert np.all(c[held] == 0.0) and np.abs(c).max() > 1e-4


def test_plate_bending_needs_fewer_iterations_and_reaches_the_same_equilibrium():
    t = et.random_sheet(400, seed=0, k1=0.01, k2=0.01)
    loads = et.scenes.plate_bending(t, force=0.01 * et.force_unit(t))
    co = et.equilibrate(t, loads)
    lin = et.equilibrate(t, loads, corotational=False)
    assert co.converged and lin.converged and co.stable and lin.stable
    assert co.stats["corotational_moves"] > 0 and lin.stats["corotational_moves"] == 0
    assert co.iterations < lin.iterations and co.stats["factorizations"] < lin.stats["factorizations"]
    np.testing.assert_allclose(co.tissue.positions, lin.tissue.positions, atol=1e-7)
    assert co.energy == pytest.approx(lin.energy, rel=1e-10)


def test_planar_solves_keep_linear_updates_unless_asked(sheet):
    loads = et.scenes.shear(sheet, force=3.0 * et.force_unit(sheet))
    auto = et.equilibrate(sheet, loads)
    on = et.equilibrate(sheet, loads, corotational=True)
    assert auto.planar and auto.stats["corotational_moves"] == 0 and on.stats["corotational_moves"] > 0
    assert auto.converged and on.converged


def test_corotational_value_is_checked(sheet):
    with pytest.raises(ValueError, match="corotational"):
        et.equilibrate(sheet, corotational="yes")
