"""``equilibrate(..., continuation="path")``: the equilibrium on the branch connected to the start.

The 300-cell shear scene of ``studies/bench_globalization.py`` (``k1 = k2 = 0.01``) snaps through
at about 1.45 F0 (``--fold``); a direct solve at 2 F0 converges to a stable state of another
branch. Following the branch reports where it ends instead.
"""

from __future__ import annotations

import numpy as np
import pytest

import equitissue as et
from equitissue.solvers.branch import scaled_loads as _scaled


@pytest.fixture(scope="module")
def sheet():
    return et.random_sheet(300, seed=0, k1=0.01, k2=0.01)


def shear(sheet, f):
    return et.scenes.shear(sheet, force=f * et.force_unit(sheet))


def test_tension_follows_to_the_direct_solution(sheet):
    loads = shear(sheet, 1.0)
    path = et.equilibrate(sheet, loads, continuation="path")
    direct = et.equilibrate(sheet, loads)
    assert path.converged and path.reason is et.Reason.CONVERGED_RESIDUAL and path.stable
    assert path.stats["path_reached"] == 1.0 and path.stats["path_points"] > 2
    assert "on the branch from the start" in path.message
    assert np.abs(path.tissue.positions - direct.tissue.positions).max() < 1e-8
    assert direct.stats["indefinite_iterates"] is False and "another branch" not in direct.message


def test_snap_through_is_reported_not_jumped(sheet):
    loads = shear(sheet, 2.0)
    r = et.equilibrate(sheet, loads, continuation="path")
    assert not r.converged and r.reason is et.Reason.DIVERGED_UNSTABLE_PATH and r.stable is None
    assert "limit point" in r.message and r.residual > 1e-3  # not an equilibrium of the full load
    s = r.stats["path_reached"]
    assert 0.5 < s < 1.0
    # the state returned is a stable equilibrium of the partial load s, next to where the branch ends
    partial = _scaled(loads, s, sheet.positions)
    at = et.equilibrate(r.tissue, partial, max_iter=3)
    assert at.converged and at.stable and at.iterations <= 1
    assert np.abs(at.tissue.positions - r.tissue.positions).max() < 1e-6
    # the lowest eigenvalue is nearly zero there (a fold), unlike at the start's neighbourhood
    assert at.stability.lowest_eigenvalue < 0.1 * et.check_stability(
        et.equilibrate(sheet, _scaled(loads, 0.25, sheet.positions)).tissue,
        _scaled(loads, 0.25, sheet.positions), planar=True).lowest_eigenvalue
    # the direct solve converges elsewhere, and says that it may have
    direct = et.equilibrate(sheet, loads)
    assert direct.converged and direct.stats["indefinite_iterates"] is True
    assert "may lie on another branch" in direct.message
    assert np.linalg.norm(direct.tissue.positions - r.tissue.positions, axis=1).max() > 0.1


def test_dead_compression_of_a_free_sheet_is_unstable_from_the_start(sheet):
    r = et.equilibrate(sheet, et.scenes.uniaxial(sheet, force=-0.5 * et.force_unit(sheet)), continuation="path")
    assert not r.converged and r.reason is et.Reason.DIVERGED_UNSTABLE_PATH
    assert "not stable at its first point" in r.message
    assert r.stats["path_points"] == 1 and r.stats["path_reached"] < 0.01


def test_buckling_under_displacement_control_is_a_bifurcation():
    t = et.random_sheet(200, seed=3, k1=0.01, k2=0.01)
    r = et.equilibrate(t, et.scenes.stretch(t, -0.03), planar=False, continuation="path")
    assert not r.converged and r.reason is et.Reason.DIVERGED_UNSTABLE_PATH
    assert "bifurcation" in r.message and 0.0 < r.stats["path_reached"] < 1.0
    direct = et.equilibrate(t, et.scenes.stretch(t, -0.03), planar=False)
    assert direct.converged and direct.stable is False  # the start's branch past the bifurcation, a saddle


def test_unloaded_path_is_the_direct_solve(sheet):
    r = et.equilibrate(sheet, None, continuation="path")
    assert r.converged and "path_points" not in r.stats


@pytest.mark.parametrize("kwargs, words", [
    (dict(method="rk4", continuation="path"), "Newton option"),
    (dict(continuation="paths"), "'auto', True, False or 'path'"),
])
def test_bad_arguments(sheet, kwargs, words):
    with pytest.raises(ValueError, match=words):
        et.equilibrate(sheet, None, **kwargs)


@pytest.mark.parametrize("f, flagged", [(1.0, False), (2.0, True)])
def test_load_stepping_counts_every_increment(sheet, f, flagged):
    """Past the snap the jump happens in one increment; the last one may be harmless."""
    r = et.equilibrate(sheet, shear(sheet, f), continuation=True)
    assert r.converged and r.stats["load_steps"] >= 1
    assert (r.stats["indefinite_increments"] > 0) is flagged and r.stats["indefinite_iterates"] is flagged
    assert ("may lie on another branch" in r.message) is flagged


def test_soft_plate_leaves_its_nearly_singular_flat_start():
    """Bending 1e4 times softer than stretching: the flat start's linear response to the tip loads
    moves the plate by about 1e4 cell sizes, which its membrane then stiffens. The path's opening step
    is cut to one the predictor can take and its metric counts moves of the tissue's own size, so
    it leaves the start (it could not before) and finds where the hanging plate snaps."""
    base = et.random_sheet(100, seed=0)
    plate = et.Tissue(base.positions, base.links, k1=1e-4, k2=1e-4, k3=1.0)
    loads = et.scenes.plate_bending(plate, 0.1 * et.force_unit(plate))
    r = et.equilibrate(plate, loads, continuation="path")
    assert r.reason is et.Reason.DIVERGED_UNSTABLE_PATH and "limit point" in r.message
    s = r.stats["path_reached"]
    assert 0.01 < s < 0.05 and r.stats["path_points"] > 20
    at = et.equilibrate(r.tissue, _scaled(loads, s, plate.positions), max_iter=3)
    assert at.converged and at.stable and at.iterations <= 1
    assert np.abs(r.tissue.positions[:, 2]).max() > 5.0  # hanging, far from the linear prediction
