"""Cells that divide and leave: Division, Extrusion and the cell stress measure."""

from __future__ import annotations

import json

import numpy as np
import pytest

import equitissue as et
from equitissue.mechanics import cell_stress, cell_tension
from equitissue.plasticity.cells import isolates_neighbour
from equitissue.plasticity.protocol import Context, default_link_rule, event_type
from equitissue.tissue import pair_keys


def context(tissue, loads=None, link_rule=default_link_rule):
    params = et.PlasticityParams().resolved(tissue)
    loads = et.Loads(tissue) if loads is None else loads
    return Context(tissue=tissue, reactions=np.zeros((tissue.n_particles, 3)), time=0.0,
                   loads=loads, params=params, link_rule=link_rule)


@pytest.fixture(scope="module")
def sheet():
    return et.triangular_sheet(7, 7)


@pytest.fixture(scope="module")
def stretched():
    """A random sheet pulled along x, at equilibrium (links under tension)."""
    s = et.random_sheet(80, seed=2)
    r = et.equilibrate(s, et.scenes.uniaxial(s, force=0.5 * et.force_unit(s)))
    assert r.converged
    return r.tissue


def centre(tissue):
    c = tissue.positions.mean(axis=0)
    return int(np.argmin(np.linalg.norm(tissue.positions - c, axis=1)))


def neighbours(tissue, i):
    ends = tissue.links[(tissue.links == i).any(axis=1)]
    return set(np.where(ends[:, 0] == i, ends[:, 1], ends[:, 0]).tolist())


def rule_k3(value):
    def rule(tissue, pairs):
        out = default_link_rule(tissue, pairs)
        out["k3"] = np.full(len(pairs), value)
        return out
    return rule


def module_rate(ctx):
    """A module-level rate function (restorable from a checkpoint)."""
    return 0.02 * (ctx.tissue.cell_type + 1.0)


# ------------------------------------------------------------------ division geometry
def test_division_geometry_sides_and_links(sheet):
    t = sheet.copy()
    t.cell_type[:] = 2
    m = centre(t)
    x = t.positions[m].copy()
    before = neighbours(t, m)
    ev = et.Division(axis="random", offset=0.4)
    ch = ev.apply(context(t), m, t, np.random.default_rng(3))
    new = ch.tissue
    p = t.n_particles
    assert (ch.a, ch.b) == (m, p) and new.n_particles == p + 1
    np.testing.assert_array_equal(ch.parents, [*range(p), m])
    np.testing.assert_array_equal(sheet.positions, t.positions)  # the input is not edited
    xm, xp = new.positions[m], new.positions[p]
    np.testing.assert_allclose(0.5 * (xm + xp), x, atol=1e-15)
    np.testing.assert_allclose(np.linalg.norm(xp - xm), 0.4 * t.rest_length.mean(), rtol=1e-12)
    assert xm[2] == 0 and xp[2] == 0  # in the sheet's plane
    np.testing.assert_array_equal(new.orientations[p], t.orientations[m])
    assert new.cell_type[p] == 2 and new.cell_type[m] == 2
    axis = (xp - xm) / np.linalg.norm(xp - xm)
    minus, plus = neighbours(new, m) - {p}, neighbours(new, p) - {m}
    assert minus | plus == before and not minus & plus  # an interior cell: every neighbour on one side
    assert all((t.positions[j] - x) @ axis > 0 for j in plus)
    assert all((t.positions[j] - x) @ axis <= 0 for j in minus)
    assert p in neighbours(new, m)
    assert new.n_links == t.n_links + 1


def test_division_at_an_edge_gives_each_daughter_a_neighbour():
    # a cell with all its neighbours on one side of the division plane
    pos = np.array([[0.0, 0, 0], [1, 0.3, 0], [1, -0.3, 0], [2, 0, 0]])
    t = et.Tissue(pos, [[0, 1], [0, 2], [1, 2], [1, 3], [2, 3]])
    ev = et.Division()
    rng = np.random.default_rng(0)
    for _ in range(20):
        new = ev.apply(context(t), 0, t, rng).tissue
        assert neighbours(new, 0) - {4} and neighbours(new, 4) - {0}
        assert (new.degree() > 0).all()


def test_surviving_links_keep_their_arrays_and_new_links_follow_the_rule(stretched):
    t = stretched.copy()
    rng = np.random.default_rng(0)
    t.k1 = rng.uniform(0.01, 0.02, t.n_links)
    t.f_star = rng.uniform(0.3, 0.4, t.n_links)
    t.rest_length = t.rest_length * rng.uniform(0.98, 1.02, t.n_links)
    m = centre(t)
    ch = et.Division().apply(context(t, link_rule=rule_k3(7.0)), m, t, rng)
    new = ch.tissue
    old_keys = pair_keys(t.links, new.n_particles)
    new_keys = pair_keys(new.links, new.n_particles)
    mine = (t.links == m).any(axis=1)
    kept = np.isin(new_keys, old_keys[~mine])
    assert kept.sum() == (~mine).sum()
    order = np.argsort(old_keys)
    src = order[np.searchsorted(old_keys[order], new_keys[kept])]
    for name in ("t0", "n0", "rest_length", "k1", "k2", "k3", "f_star"):
        np.testing.assert_array_equal(getattr(new, name)[kept], getattr(t, name)[src])
    np.testing.assert_array_equal(new.k3[~kept], 7.0)
    np.testing.assert_array_equal(new.cell_type, np.concatenate([t.cell_type, t.cell_type[[m]]]))


def test_new_links_are_stress_free_in_a_stressed_sheet(stretched):
    t = stretched
    m = centre(t)
    ch = et.Division(axis="stress").apply(context(t), m, t, np.random.default_rng(1))
    new = ch.tissue
    fresh = (new.links == m).any(axis=1) | (new.links == ch.b).any(axis=1)
    only = et.Tissue.from_arrays(new.to_arrays())
    only.remove_links(np.flatnonzero(~fresh))
    assert only.n_links == fresh.sum() >= 4
    assert et.energy(only) < 1e-15  # rounding of 2 - tA.u + tB.u
    np.testing.assert_allclose(only.link_lengths(), only.rest_length, rtol=1e-15)
    F, M = et.forces(only, constrained=False)
    assert np.abs(F).max() < 1e-14 and np.abs(M).max() < 1e-14


# ------------------------------------------------------------------ division axis
def test_stress_axis_follows_the_pull(stretched):
    t = stretched
    ev = et.Division(axis="stress")
    interior = np.flatnonzero(np.abs(t.positions[:, 0] - t.positions[:, 0].mean()) < 2.0)
    axes = np.array([ev.division_axis(t, i, np.random.default_rng(0)) for i in interior])
    assert np.abs(axes[:, 2]).max() == 0
    # pulled along x: the most tensile axis is close to x for most interior cells
    assert np.median(np.abs(axes[:, 0])) > 0.9
    S = cell_stress(t, interior)
    top = np.array([np.linalg.eigh(s[:2, :2])[1][:, 1] for s in S])
    np.testing.assert_allclose(np.abs(np.einsum("ki,ki->k", top, axes[:, :2])), 1.0, atol=1e-12)


def test_stress_axis_of_a_stress_free_cell_is_random(sheet):
    ev = et.Division(axis="stress")
    a1 = ev.division_axis(sheet, 10, np.random.default_rng(1))
    a2 = ev.division_axis(sheet, 10, np.random.default_rng(2))
    assert abs(a1 @ a2) < 1 - 1e-6 and a1[2] == 0
    np.testing.assert_allclose(np.linalg.norm(a1), 1.0)


def test_random_axis_lies_in_the_plane_of_a_tilted_cell(sheet):
    t = sheet.copy()
    R = et.mechanics.geometry.expmap(np.array([0.7, -0.2, 0.4]))
    t.orientations[:] = R
    axis = et.Division().division_axis(t, 3, np.random.default_rng(0))
    assert abs(axis @ R[:, 2]) < 1e-14


# ------------------------------------------------------------------ rates
def test_rates_shape_values_and_cell_types(sheet):
    t = sheet.copy()
    t.cell_type[::3] = 1
    ctx = context(t)
    r = et.Division(0.05, cell_types=[1]).rates(ctx)
    assert r.shape == (t.n_particles,)
    np.testing.assert_array_equal(r, np.where(t.cell_type == 1, 0.05, 0.0))
    np.testing.assert_array_equal(et.Division(0.05).rates(ctx), 0.05)
    np.testing.assert_allclose(et.Division(module_rate).rates(ctx), 0.02 * (t.cell_type + 1))


def test_stress_dependent_rates(stretched):
    ctx = context(stretched)
    p = cell_tension(stretched)
    assert p.max() > 0.05  # the sheet is stretched
    r = et.Division(0.01, stress_scale=0.1).rates(ctx)
    np.testing.assert_allclose(r, 0.01 * np.exp(p / 0.1), rtol=1e-14)
    assert r[np.argmax(p)] > r[np.argmin(p)]
    slower = et.Extrusion(0.01, stress_scale=-0.1).rates(ctx)
    allowed = ~isolates_neighbour(stretched)
    np.testing.assert_allclose(slower[allowed], 0.01 * np.exp(-p[allowed] / 0.1), rtol=1e-14)


def test_cell_tension_of_a_uniformly_stretched_lattice():
    t = et.triangular_sheet(6, 6)
    t.rest_length = t.rest_length / 1.01  # every link at strain 1%
    i = centre(t)
    # six links of length d and tension T = k3 (d - ell): sum of 1/2 d T u u over 6 directions = 3/2 d T I
    d, T = 1.0, 1.0 * (1.0 - 1 / 1.01)
    np.testing.assert_allclose(cell_stress(t, [i])[0][:2, :2], 1.5 * d * T * np.eye(2), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(cell_tension(t, [i]), 1.5 * d * T, rtol=1e-12)


def test_bad_rate_functions_and_parameters_are_named(sheet):
    ctx = context(sheet)
    with pytest.raises(ValueError, match="cell 4"):
        et.Division(lambda c: np.where(np.arange(c.tissue.n_particles) == 4, -1.0, 0.1)).rates(ctx)
    with pytest.raises(ValueError, match="shape"):
        et.Extrusion(lambda c: np.ones(3)).rates(ctx)
    for kw, match in ((dict(rate=-1), "rate"), (dict(rate=0.1, stress_scale=0), "stress_scale"),
                      (dict(offset=1.5), "offset"), (dict(axis="long"), "axis"),
                      (dict(cell_types=[-1]), "cell_types")):
        with pytest.raises(ValueError, match=match):
            et.Division(**kw)


# ------------------------------------------------------------------ extrusion
def test_extrusion_removes_the_cell_and_its_links(stretched):
    t = stretched
    i = centre(t)
    ch = et.Extrusion().apply(context(t), i, t, np.random.default_rng(0))
    new = ch.tissue
    assert new.n_particles == t.n_particles - 1 and ch.a == i
    assert new.n_links == t.n_links - t.degree()[i]
    np.testing.assert_array_equal(ch.parents, np.delete(np.arange(t.n_particles), i))
    np.testing.assert_array_equal(new.positions, t.positions[ch.parents])
    assert t.n_particles == stretched.n_particles  # the input is not edited


def test_extrusion_never_isolates_a_particle():
    pos = np.array([[0.0, 0, 0], [1, 0, 0], [0.5, 0.8, 0], [2, 0, 0]])
    t = et.Tissue(pos, [[0, 1], [0, 2], [1, 2], [1, 3]])  # particle 3 hangs on 1 alone
    ev = et.Extrusion(0.1)
    r = ev.rates(context(t))
    np.testing.assert_array_equal(r, [0.1, 0.0, 0.1, 0.1])  # 1 is 3's only link partner
    with pytest.raises(ValueError, match="cell 1 would leave a neighbour without links"):
        ev.apply(context(t), 1, t, np.random.default_rng(0))


# ------------------------------------------------------------------ atomicity, json
def test_failed_events_leave_the_tissue_unchanged(sheet):
    t = sheet.copy()
    snapshot = t.to_arrays()
    with pytest.raises(et.InvalidTissueError, match="k3"):
        et.Division().apply(context(t, link_rule=rule_k3(-1.0)), 5, t, np.random.default_rng(0))
    with pytest.raises(ValueError, match="out of range"):
        et.Extrusion().apply(context(t), t.n_particles, t, np.random.default_rng(0))
    for k, v in snapshot.items():
        np.testing.assert_array_equal(t.to_arrays()[k], v)


@pytest.mark.parametrize("event", [
    et.Division(0.03, stress_scale=0.2, cell_types=[1, 2], axis="stress", offset=0.3),
    et.Division(module_rate),
    et.Extrusion(0.01, stress_scale=-0.5),
    et.Extrusion(module_rate, cell_types=[0]),
])
def test_json_round_trip(event, sheet):
    data = json.loads(json.dumps(event.to_json()))
    back = event_type(event.name).from_json(data)
    assert type(back) is type(event) and back.to_json() == event.to_json()
    ctx = context(sheet)
    np.testing.assert_array_equal(back.rates(ctx), event.rates(ctx))


def test_lambda_rates_cannot_be_restored():
    data = json.loads(json.dumps(et.Division(lambda ctx: 0.0).to_json()))
    with pytest.raises(ValueError, match="pass the event again"):
        et.Division.from_json(data)


# ------------------------------------------------------------------ equilibrium after events
def test_equilibrate_after_division_and_extrusion(stretched):
    t = stretched
    rng = np.random.default_rng(5)
    ch = et.Division(axis="stress").apply(context(t), centre(t), t, rng)
    grown = ch.tissue
    link = np.flatnonzero(pair_keys(grown.links, grown.n_particles) == pair_keys([[ch.a, ch.b]], grown.n_particles))
    assert len(link) == 1
    grown.rest_length[link] = 1.0  # the daughter link relaxed to d0 (eq linklength): the daughters push
    before = np.linalg.norm(grown.positions[ch.b] - grown.positions[ch.a])
    loads = et.scenes.uniaxial(grown, force=0.5 * et.force_unit(t))
    r = et.equilibrate(grown, loads)
    assert r.converged
    after = np.linalg.norm(r.tissue.positions[ch.b] - r.tissue.positions[ch.a])
    assert after > before + 0.1
    # the pushing daughter pair is compressed, its neighbours are pushed apart
    assert cell_tension(r.tissue, [ch.a, ch.b]).max() < 0
    out = et.Extrusion().apply(context(r.tissue), centre(r.tissue), r.tissue, rng)
    r2 = et.equilibrate(out.tissue, et.scenes.uniaxial(out.tissue, force=0.5 * et.force_unit(t)))
    assert r2.converged and r2.tissue.n_particles == grown.n_particles - 1


def test_vtk_export_carries_cell_types(sheet, tmp_path):
    pytest.importorskip("meshio")
    t = sheet.copy()
    t.cell_type[:5] = 3
    new = et.Division().apply(context(t), 2, t, np.random.default_rng(0)).tissue
    mesh = et.vtk.tissue_mesh(new)
    np.testing.assert_array_equal(mesh.point_data["cell_type"], new.cell_type)
    assert mesh.point_data["cell_type"][-1] == 3


def test_cell_stress_of_a_subset_equals_the_full_one(stretched):
    cells = [3, 17, 40]
    np.testing.assert_allclose(cell_stress(stretched, cells), cell_stress(stretched)[cells], rtol=0, atol=1e-15)
    np.testing.assert_allclose(cell_tension(stretched, cells), cell_tension(stretched)[cells], rtol=0, atol=1e-15)


def test_division_in_a_slab_is_stress_free_and_in_the_cells_plane():
    slab = et.random_slab(60, seed=1)
    R = et.mechanics.geometry.expmap(np.random.default_rng(4).normal(scale=0.5, size=(slab.n_particles, 3)))
    t = et.Tissue(slab.positions, slab.links, orientations=R)
    m = centre(t)
    ch = et.Division().apply(context(t), m, t, np.random.default_rng(0))
    new = ch.tissue
    axis = new.positions[ch.b] - new.positions[ch.a]
    assert abs(axis @ R[m][:, 2]) < 1e-14
    F, M = et.forces(new, constrained=False)
    assert np.abs(F).max() < 1e-13 and np.abs(M).max() < 1e-13


# ------------------------------------------------------------------ through the engine
def engine_run(tissue, loads, events, n, **kw):
    from equitissue.plasticity import Plasticity, PlasticityParams
    from equitissue.plasticity.observers import Observers

    return Plasticity(PlasticityParams(), events=events).run(
        tissue, loads, events=n, seed=4, progress=False, observe=Observers(interval=0.5), **kw)


@pytest.fixture(scope="module")
def patch_sheet():
    s = et.random_sheet(50, seed=7)
    c = s.positions.mean(axis=0)
    s.cell_type[np.linalg.norm(s.positions - c, axis=1) < 2.0] = 1
    return s, et.scenes.clamp(s)


def test_division_and_extrusion_run_in_the_engine(patch_sheet, tmp_path):
    from equitissue.plasticity import Plasticity, builtin_events

    tissue, loads = patch_sheet
    events = [*builtin_events(), et.Division(0.2, cell_types=[1], axis="stress"), et.Extrusion(0.1, cell_types=[0])]
    r = engine_run(tissue, loads, events, 30, checkpoint=tmp_path / "ck.npz")
    codes = {v: k for k, v in r.event_names.items()}
    kinds = r.events["kind"]
    n_div, n_ext = int((kinds == codes["division"]).sum()), int((kinds == codes["extrusion"]).sum())
    assert n_div >= 2 and n_ext >= 1
    t = r.tissue
    assert t.n_particles == tissue.n_particles + n_div - n_ext
    assert r.loads.n_particles == t.n_particles
    # daughters are of the mother's type; only type-0 cells left
    assert (t.cell_type == 1).sum() == (tissue.cell_type == 1).sum() + n_div
    assert (t.cell_type == 0).sum() == (tissue.cell_type == 0).sum() - n_ext
    assert (t.degree() > 0).all()
    # the run's end state is an equilibrium
    assert np.abs(et.forces(t, r.loads)[0]).max() < 1e-8
    # the checkpoint names both event types and resumes with them
    resumed = Plasticity.resume(tmp_path / "ck.npz", events=34, progress=False)
    assert resumed.n_events == 34 and resumed.tissue.n_particles == resumed.loads.n_particles
