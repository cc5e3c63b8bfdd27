"""The per-link rest-length factor of ``Loads`` (``rest_scale``): equilibria, stiffness, storage, continuation.

Reference: the same tissue built with its rest lengths scaled (``Tissue(..., rest_length=...)``),
solved without the factor.
"""

from __future__ import annotations

import numpy as np
import pytest

import equitissue as et


def sheet_and_factor(seed: int = 3):
    """A small sheet held by its x-stripes and a factor that shrinks the links of a middle stripe."""
    t = et.random_sheet(60, seed=seed, k1=0.05, k2=0.05)
    mid = t.positions[t.links].mean(axis=1)[:, 0]
    stripe = np.abs(mid - np.median(mid)) < 1.5
    return t, stripe


def scaled_tissue(t: et.Tissue, factor: np.ndarray) -> et.Tissue:
    return et.Tissue(t.positions, t.links, t.orientations, t.t0, t.n0, t.rest_length * factor, t.k1, t.k2, t.k3,
                     t.f_star)


def test_equilibrate_with_the_factor_is_the_tissue_with_scaled_rest_lengths():
    t, stripe = sheet_and_factor()
    factor = np.where(stripe, 0.85, 1.0) * np.random.default_rng(0).uniform(0.97, 1.03, t.n_links)
    held = et.scenes.stretch(t, 0.02)
    loads = et.scenes.stretch(t, 0.02)
    loads.rest_scale = et.Loads(t, rest_scale=factor).rest_scale
    a = et.equilibrate(t, loads, planar=True, tol=1e-12)
    b = et.equilibrate(scaled_tissue(t, factor), held, planar=True, tol=1e-12)
    assert a.converged and b.converged and a.iterations > 1
    np.testing.assert_allclose(a.tissue.positions, b.tissue.positions, rtol=0, atol=1e-10)
    np.testing.assert_allclose(a.reactions, b.reactions, rtol=0, atol=1e-10)
    np.testing.assert_array_equal(a.tissue.rest_length, t.rest_length)  # the factor belongs to the loads
    Ka, _ = et.stiffness_matrix(a.tissue, loads, planar=True)
    Kb, _ = et.stiffness_matrix(b.tissue, held, planar=True)
    assert abs(Ka - Kb).max() < 1e-9
    assert et.check_stability(a.tissue, loads).negative_modes == et.check_stability(b.tissue, held).negative_modes


def test_the_factor_is_checked_naming_the_link_and_stored():
    t, _ = sheet_and_factor()
    bad = np.ones(t.n_links)
    bad[7] = -0.5
    with pytest.raises(et.InvalidLoadsError, match=r"rest_scale\[7\].*link 7"):
        et.Loads(t, rest_scale=bad)
    with pytest.raises(et.InvalidLoadsError, match="one factor per link"):
        et.Loads(t, rest_scale=np.ones(t.n_links + 1))
    plain = et.Loads(t)
    assert "loads/rest_scale" not in plain.to_arrays() and et.Loads.from_arrays(t, plain.to_arrays()).rest_scale is None
    factor = np.linspace(0.8, 1.2, t.n_links)
    back = et.Loads.from_arrays(t, et.Loads(t, rest_scale=factor).to_arrays())
    np.testing.assert_array_equal(back.rest_scale, factor)
    np.testing.assert_array_equal(et.Loads(t, rest_scale=0.9).rest_scale, np.full(t.n_links, 0.9))


def test_saved_with_io(tmp_path):
    t, _ = sheet_and_factor()
    factor = np.linspace(0.9, 1.1, t.n_links)
    et.io.save(tmp_path / "s.npz", t, loads=et.Loads(t, rest_scale=factor))
    np.testing.assert_array_equal(et.io.load(tmp_path / "s.npz")["loads"].rest_scale, factor)


def test_continuation_in_the_rest_length_follows_equilibrate():
    t, stripe = sheet_and_factor()

    low, _ = et.scenes.stripes(t, "x", 0.1)

    def loads_at(s):  # one end clamped, the other free: the shrinking stripe pulls it in
        return et.Loads(t, rest_scale=np.where(stripe, 1.0 - s, 1.0)).fix(low).lock_rotation(low)

    path = et.continuation(t, loads_at, 0.0, 0.3, step=0.03, planar=True, progress=False,
                           measure=lambda st: float(st.positions[:, 0].max()))
    assert path.message == "reached stop" and path.parameter[-1] == 0.3
    assert np.all(np.diff(path.measure) < 0)  # the shrinking stripe pulls the sheet together
    for i in (len(path) // 2, len(path) - 1):
        ref = et.equilibrate(path.states[i - 1], loads_at(float(path.parameter[i])), planar=True, tol=1e-12)
        np.testing.assert_allclose(path.states[i].positions, ref.tissue.positions, rtol=0, atol=1e-8)


def test_stored_loads_read_without_a_tissue_keep_every_field_and_a_stand_in_is_no_tissue():
    t = et.random_sheet(30, seed=1)
    loads = et.scenes.uniaxial(t, force=0.2).anchor([3], 5.0)
    loads.rest_scale = np.linspace(0.9, 1.1, t.n_links)
    back = et.Loads.from_arrays(None, loads.to_arrays())  # sized by the arrays (a load schedule's entries)
    for name in (*et.Loads.FIELDS, *et.Loads.OPTIONAL):
        assert np.array_equal(getattr(back, name), getattr(loads, name), equal_nan=True), name
    bad = loads.to_arrays()
    bad["loads/rest_scale"] = bad["loads/rest_scale"].copy()
    bad["loads/rest_scale"][4] = -1.0
    with pytest.raises(et.InvalidLoadsError, match=r"rest_scale\[4\]"):
        et.Loads.from_arrays(None, bad)

    class Size:
        n_particles, positions = 30, np.zeros((30, 3))

    with pytest.raises(TypeError, match="^Loads: tissue must be a Tissue, not Size"):
        et.Loads(Size())


@pytest.mark.parametrize("form", ["constant", "schedule", "function"])
def test_a_plastic_run_refuses_the_factor_before_running(form):
    from equitissue.plasticity import Plasticity

    t = et.random_sheet(40, seed=1)
    scaled = et.Loads(t, rest_scale=0.95)
    loads = {"constant": scaled, "schedule": [(0.0, et.Loads(t)), (1.0, scaled)],
             "function": lambda s: scaled}[form]
    before = t.rest_length.copy()
    with pytest.raises(et.InvalidLoadsError, match="rest_scale: is one factor per link, and a plastic run"):
        Plasticity().run(t, loads, events=5, seed=1, progress=False, load_interval=1.0 if form == "function" else None)
    assert np.array_equal(t.rest_length, before)
