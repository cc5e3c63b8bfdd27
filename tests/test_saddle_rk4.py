"""``stable=True`` against the paper's RK4 relaxation started at the saddle (issue: the right equilibrium).

From the saddle Newton returns by default, RK4 (eqs relaxF, relaxM) is started
with a random perturbation of 1e-6 cell sizes and run until it settles; it must
reach the minimum that ``equilibrate(..., stable=True)`` returns (energy to 1e-8
relative; positions after the gauge, up to the z-mirror image, which is an exact
symmetry of a flat sheet). Measured: energies equal to 2e-13 (wrinkling) and 8e-12
(buckling), positions to 3e-5 and 5e-6. Slow: RK4 takes 5e4-1.5e5 steps to leave the
saddle and settle. (A trust-region descent, ``globalization="trust-region"``, settles the
wrinkling sheet in another, lower minimum: 1.3e-6 lower in energy, 0.77 cell sizes away.)
"""

from __future__ import annotations

import numpy as np
import pytest

import equitissue as et


def _scene(name: str):
    if name == "wrinkling":  # stretched soft sheet, k1/k3 = 1e-3: a saddle in 3D (studies/RESULTS.md)
        t = et.random_sheet(50, seed=1, k1=1e-3, k2=1e-3)  # 3 unstable modes, the lowest -0.11
        return t, et.scenes.uniaxial(t, force=2.4 * et.force_unit(t))
    t = et.random_sheet(100, seed=1, k1=0.01, k2=0.01)  # held ends, beyond the buckling strain
    return t, et.scenes.stretch(t, -0.02)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["wrinkling", "buckling"])
def test_rk4_from_the_perturbed_saddle_reaches_the_stable_true_minimum(name):
    t, loads = _scene(name)
    saddle = et.equilibrate(t, loads, planar=False)
    assert saddle.converged and saddle.stable is False
    minimum = et.equilibrate(t, loads, planar=False, stable=True)
    assert minimum.converged and minimum.stable is True
    start = saddle.tissue.copy()
    start.positions = start.positions + 1e-6 * np.random.default_rng(0).normal(size=start.positions.shape)
    relaxed = et.equilibrate(start, loads, method="rk4", tol=1e-8, max_time=1500)
    assert relaxed.converged and relaxed.stable is True
    assert relaxed.energy == pytest.approx(minimum.energy, rel=1e-8)
    q = et.remove_rigid_motion(t, relaxed.tissue, loads).positions
    mirror = q * [1.0, 1.0, -1.0]
    gap = min(np.abs(q - minimum.tissue.positions).max(), np.abs(mirror - minimum.tissue.positions).max())
    assert gap < 1e-4
