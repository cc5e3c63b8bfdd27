"""The event protocol of the Gillespie engine: built-ins through it, user events, particle-count
changes, checkpoints of the event types and the link rule."""

from __future__ import annotations

import numpy as np
import pytest

import equitissue as et
from equitissue.io.checkpoint import load_checkpoint, save_checkpoint
from equitissue.plasticity import (
    FIRST_USER_CODE,
    Change,
    EventKind,
    LinkInsertion,
    LinkRemoval,
    Plasticity,
    PlasticityParams,
    builtin_events,
    default_link_rule,
    pinned_blas_threads,
    register_event,
)
from equitissue.plasticity.observers import Observers

TISSUE = et.Tissue.FIELDS


def same_run(a, b) -> None:
    """Every array of two runs equal bit for bit (except wall-clock times)."""
    assert a.time == b.time and a.n_events == b.n_events and a.n_steps == b.n_steps
    assert a.samples.keys() == b.samples.keys()
    for k in a.samples:
        assert np.array_equal(a.samples[k], b.samples[k], equal_nan=True), k
    for k in a.events:
        if k != "wall":
            assert np.array_equal(a.events[k], b.events[k], equal_nan=True), k
    for k in TISSUE:
        assert np.array_equal(getattr(a.tissue, k), getattr(b.tissue, k)), k


@pytest.fixture(scope="module")
def clamped():
    sheet = et.random_sheet(50, seed=7)
    with pinned_blas_threads(1):
        t = et.equilibrate(sheet, et.scenes.uniaxial(sheet, force=1.5 * et.force_unit(sheet))).tissue
    return t, et.scenes.clamp(t)


@register_event
class Stiffening:
    """Links longer than ``length`` get ``k3`` doubled, at ``rate`` each (1/s)."""

    name = "test_stiffening"

    def __init__(self, rate: float = 0.05, length: float = 1.0) -> None:
        self.rate, self.length = rate, length

    def rates(self, ctx):
        return np.where(ctx.tissue.link_lengths() > self.length, self.rate, 0.0)

    def apply(self, ctx, index, tissue, rng):
        tissue.k3 = tissue.k3.copy()
        tissue.k3[index] *= 2.0
        a, b = tissue.links[index]
        return Change(tissue, a=int(a), b=int(b), value=float(tissue.k3[index]))

    def to_json(self):
        return {"rate": self.rate, "length": self.length}

    @classmethod
    def from_json(cls, data):
        return cls(**data)


def _with_particles(tissue: et.Tissue, keep: np.ndarray, extra: np.ndarray) -> tuple[et.Tissue, np.ndarray]:
    """``tissue`` restricted to the particles ``keep`` (their links among them) plus new particles at
    ``extra`` (M, 3), built with the Tissue constructor; returns it and the parents map."""
    index = np.full(tissue.n_particles, -1)
    index[keep] = np.arange(len(keep))
    links = index[tissue.links]
    alive = (links >= 0).all(axis=1)
    m = len(extra)
    new = et.Tissue(np.concatenate([tissue.positions[keep], extra]), links[alive],
                    orientations=np.concatenate([tissue.orientations[keep], np.broadcast_to(np.eye(3), (m, 3, 3))]),
                    t0=tissue.t0[alive], n0=tissue.n0[alive], rest_length=tissue.rest_length[alive],
                    k1=tissue.k1[alive], k2=tissue.k2[alive], k3=tissue.k3[alive], f_star=tissue.f_star[alive],
                    normal_rule=tissue.normal_rule)
    new.link_defaults = dict(tissue.link_defaults)
    return new, np.concatenate([keep, np.full(m, -1)])


@register_event
class Budding:
    """A particle buds a daughter 0.6 cell sizes away (random direction in the plane), linked to it."""

    name = "test_budding"

    def __init__(self, rate: float = 0.02) -> None:
        self.rate = rate

    def rates(self, ctx):
        return np.full(ctx.tissue.n_particles, self.rate)

    def apply(self, ctx, index, tissue, rng):
        angle = rng.uniform(0.0, 2.0 * np.pi)
        at = tissue.positions[index] + 0.6 * np.array([np.cos(angle), np.sin(angle), 0.0])
        new, parents = _with_particles(tissue, np.arange(tissue.n_particles), at[None])
        parents[-1] = index
        new.add_links([[index, new.n_particles - 1]])
        return Change(new, parents=parents, a=int(index), b=new.n_particles - 1)

    def to_json(self):
        return {"rate": self.rate}

    @classmethod
    def from_json(cls, data):
        return cls(**data)


@register_event
class Loss:
    """A particle and its links are removed."""

    name = "test_loss"

    def __init__(self, rate: float = 0.02) -> None:
        self.rate = rate

    def rates(self, ctx):
        return np.full(ctx.tissue.n_particles, self.rate)

    def apply(self, ctx, index, tissue, rng):
        keep = np.delete(np.arange(tissue.n_particles), index)
        new, parents = _with_particles(tissue, keep, np.zeros((0, 3)))
        return Change(new, parents=parents, a=int(index))

    def to_json(self):
        return {"rate": self.rate}

    @classmethod
    def from_json(cls, data):
        return cls(**data)


def run(tissue, loads, events=None, n=40, **kw):
    return Plasticity(PlasticityParams(), events=events, link_rule=kw.pop("link_rule", None)).run(
        tissue, loads, events=n, seed=3, progress=False, observe=Observers(interval=0.5), **kw)


# ---------------------------------------------------------------- built-ins
def test_builtins_given_explicitly_are_the_default_bit_for_bit(clamped):
    same_run(run(*clamped), run(*clamped, events=[LinkRemoval(), LinkInsertion()]))


def test_event_log_codes_and_names(clamped):
    r = run(*clamped, events=[*builtin_events(), Stiffening(rate=0.2)], n=60)
    assert r.event_names[int(EventKind.REMOVAL)] == "link_removal"
    assert r.event_names[FIRST_USER_CODE] == "test_stiffening"
    kinds = set(r.events["kind"].tolist())
    assert FIRST_USER_CODE in kinds and int(EventKind.REMOVAL) in kinds
    stiffened = r.events["kind"] == FIRST_USER_CODE
    assert (r.events["value"][stiffened] >= 2.0).all()  # k3 doubled at least once from 1
    assert r.tissue.k3.max() >= 2.0


def test_removal_only_never_inserts(clamped):
    r = run(*clamped, events=[LinkRemoval()], n=10)
    assert set(r.events["kind"].tolist()) <= {0, 2}
    assert r.tissue.n_links == clamped[0].n_links - 10


def test_user_event_checkpoint_resumes_bit_for_bit(clamped, tmp_path):
    events = [*builtin_events(), Stiffening(rate=0.2)]
    full = run(*clamped, events=events, n=40)
    run(*clamped, events=events, n=20, checkpoint=tmp_path / "ck.npz")
    meta = load_checkpoint(tmp_path / "ck.npz")[1]
    assert [e["name"] for e in meta["events"]] == ["link_removal", "link_insertion", "test_stiffening"]
    assert meta["events"][2]["data"] == {"rate": 0.2, "length": 1.0}
    same_run(full, Plasticity.resume(tmp_path / "ck.npz", events=40, progress=False))


def test_unknown_event_type_on_resume_is_named(clamped, tmp_path):
    ck = tmp_path / "ck.npz"
    run(*clamped, n=3, checkpoint=ck)
    arrays, meta = load_checkpoint(ck)
    meta["events"][1]["name"] = "no_such_event"
    save_checkpoint(ck, arrays, meta)
    with pytest.raises(ValueError, match="'no_such_event' is unknown.*register_event"):
        Plasticity.resume(ck, progress=False)


def test_bad_rates_and_changes_name_the_event_type(clamped):
    class Negative(Stiffening):
        name = "test_negative"

        def rates(self, ctx):
            return -super().rates(ctx) - 1.0

    with pytest.raises(ValueError, match="'test_negative': rate of candidate 0 is -1"):
        run(*clamped, events=[Negative()], n=1)
    with pytest.raises(ValueError, match=r"events\[0\]"):
        Plasticity(events=[object()])


# ---------------------------------------------------------------- link rule
def _per_link_k3(tissue):
    t = tissue.copy()
    t.k3 = np.linspace(0.8, 1.2, t.n_links)
    t.link_defaults = dict(t.link_defaults, k3=None)
    return t


def test_per_link_stiffness_is_kept_and_new_links_need_a_rule(clamped, tmp_path):
    tissue, loads = clamped
    t = _per_link_k3(tissue)
    with pytest.raises(ValueError, match="per-link k3 and no default"):
        run(t, loads, n=5)

    def rule(tis, pairs):
        return {**default_link_rule(_uniform(tis), pairs), "k3": np.full(len(pairs), 1.5)}

    r = run(t, loads, n=30, link_rule=rule, checkpoint=tmp_path / "ck.npz")
    inserted = r.events["kind"] == int(EventKind.INSERTION)
    assert inserted.any()
    assert np.isin(np.round(r.tissue.k3, 12), np.round(np.r_[t.k3, 1.5], 12)).all()
    assert (r.tissue.k3 == 1.5).sum() >= 1
    with pytest.raises(ValueError, match="link rule .*rule.*pass it again"):
        Plasticity.resume(tmp_path / "ck.npz", progress=False)
    again = Plasticity.resume(tmp_path / "ck.npz", events=35, link_rule=rule, progress=False)
    assert again.n_events == 35


def _uniform(tissue):
    t = tissue.copy()
    t.link_defaults = dict(t.link_defaults, k3=1.0)
    return t


# ------------------------------------------------------- particle-count changes
def test_loads_remap_conserves_dead_forces():
    sheet = et.random_sheet(30, seed=1)
    loads = et.scenes.uniaxial(sheet, force=2.0).anchor([3], 5.0)
    loads.fix([4], "y")
    parents = np.r_[np.arange(30), 0, 0, -1]  # particle 0 divides twice over, one newcomer
    new_t, _ = _with_particles(sheet, np.arange(30), sheet.positions[:3] + 0.3)
    remapped = loads.remap(parents, new_t)
    assert np.allclose(remapped.forces.sum(axis=0), loads.forces.sum(axis=0))
    assert np.allclose(remapped.forces[[0, 30, 31]], loads.forces[0] / 3)
    assert remapped.anchor_stiffness[3] == 5.0 and not remapped.free_translation[4, 1]
    assert not remapped.forces[32].any() and remapped.free_translation[32].all()
    assert remapped.anchor_stiffness[32] == 0.0
    with pytest.raises(et.errors.InvalidLoadsError, match="parents"):
        loads.remap(np.r_[np.arange(30), 30, 0, 0], new_t)


def test_budding_and_loss_change_the_particle_count(clamped, tmp_path):
    tissue, loads = clamped
    events = [*builtin_events(), Budding(rate=0.01), Loss(rate=0.005)]
    r = run(tissue, loads, events=events, n=40, checkpoint=tmp_path / "ck.npz")
    codes = {v: k for k, v in r.event_names.items()}
    kinds = r.events["kind"]
    n_bud, n_loss = int((kinds == codes["test_budding"]).sum()), int((kinds == codes["test_loss"]).sum())
    assert n_bud + n_loss > 0
    assert r.tissue.n_particles == tissue.n_particles + n_bud - n_loss
    assert r.loads.n_particles == r.tissue.n_particles
    s = r.samples
    if "n_particles" in s:  # ragged samples: NaN-padded to the largest count
        assert s["positions"].shape[1] == s["n_particles"].max()
        last = s["n_particles"][-1]
        assert np.isfinite(s["positions"][-1, :last]).all() and np.isnan(s["positions"][-1, last:]).all()
    assert s["groups"].shape == (r.tissue.n_particles,)
    resumed = Plasticity.resume(tmp_path / "ck.npz", events=45, progress=False)
    assert resumed.n_events == 45 and resumed.tissue.n_particles == resumed.loads.n_particles


def test_budding_resume_is_bit_for_bit(clamped, tmp_path):
    tissue, loads = clamped
    events = [*builtin_events(), Budding(rate=0.05)]
    full = run(tissue, loads, events=events, n=24)
    assert "n_particles" in full.samples
    run(tissue, loads, events=events, n=12, checkpoint=tmp_path / "ck.npz")
    same_run(full, Plasticity.resume(tmp_path / "ck.npz", events=24, progress=False))
