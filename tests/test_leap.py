"""Leap mode (equitissue.plasticity.leap): windows of events, their bounds, checkpoints and resume."""

from __future__ import annotations

import math

import numpy as np
import pytest

import equitissue as et
from equitissue.plasticity import EventKind, Plasticity, PlasticityParams, builtin_events
from equitissue.plasticity.leap import Exclusion, catch_up, relaxation_window
from equitissue.plasticity.state import read_checkpoint, read_targets

FIELDS = et.Tissue.FIELDS


@pytest.fixture(scope="module")
def sheet():
    return et.random_sheet(150, seed=2)


def leap_run(sheet, **kw):
    kw = {"leap": 1.0, "leap_hops": 1, **kw}
    return Plasticity(PlasticityParams()).run(sheet, seed=3, progress=False, **kw)


def test_defer_is_the_default_and_older_checkpoints_resume_with_end(sheet, tmp_path):
    from equitissue.io.checkpoint import load_checkpoint, save_checkpoint

    ck = tmp_path / "ck.npz"
    leap_run(sheet, events=30, checkpoint=ck)
    assert read_targets(ck).leap_conflicts == "defer"
    full = leap_run(sheet, events=60, leap_conflicts="end")
    leap_run(sheet, events=30, checkpoint=ck, leap_conflicts="end")
    arrays, meta = load_checkpoint(ck)
    del meta["targets"]["leap_conflicts"]  # as written before the option existed
    save_checkpoint(ck, arrays, meta)
    assert read_targets(ck).leap_conflicts == "end"
    resumed = Plasticity.resume(ck, events=60, progress=False)
    assert np.array_equal(full.events["time"], resumed.events["time"]) and full.n_steps == resumed.n_steps


def test_windows_hold_several_events_and_the_log_adds_up(sheet):
    run = leap_run(sheet, until=2.0)
    ev = run.events
    kinds = ev["kind"]
    removals, insertions = int(np.sum(kinds == EventKind.REMOVAL)), int(np.sum(kinds == EventKind.INSERTION))
    assert removals + insertions == run.n_events
    assert run.n_events > 2 * run.n_steps  # several events per re-equilibration
    assert run.tissue.n_links == sheet.n_links + insertions - removals
    assert np.all(np.diff(ev["time"]) >= 0) and ev["time"][-1] <= run.time == 2.0
    assert np.all(ev["residual"] <= PlasticityParams().tol)
    # one re-equilibration per window: its Newton cost is on the window's last row only
    assert np.sum(ev["iterations"] > 0) <= run.n_steps


@pytest.mark.parametrize("conflicts", ["end", "defer"])
def test_resume_in_leap_mode_is_bit_identical(sheet, tmp_path, conflicts):
    full = leap_run(sheet, events=120, leap_conflicts=conflicts)
    ck = tmp_path / "ck.npz"
    leap_run(sheet, events=60, checkpoint=ck, leap_conflicts=conflicts)
    stored = read_targets(ck)
    assert stored.leap == 1.0 and stored.leap_hops == 1 and stored.leap_conflicts == conflicts  # kept for the resume
    lag = read_checkpoint(ck).state.lag
    assert (lag is not None and lag.shape == (sheet.n_particles,) and lag.max() > 0) == (conflicts == "defer")
    resumed = Plasticity.resume(ck, events=120, progress=False)
    assert full.n_events >= 120 and full.n_events == resumed.n_events and full.n_steps == resumed.n_steps
    for k in full.samples:
        assert np.array_equal(full.samples[k], resumed.samples[k], equal_nan=True), k
    for k in full.events:
        if k != "wall":
            assert np.array_equal(full.events[k], resumed.events[k], equal_nan=True), k
    for k in FIELDS:
        assert np.array_equal(getattr(full.tissue, k), getattr(resumed.tissue, k)), k


def test_relaxation_window_is_the_largest_within_eps(sheet):
    params = PlasticityParams().resolved(sheet)
    tissue = sheet.copy()
    tissue.rest_length = tissue.rest_length * np.random.default_rng(0).uniform(0.8, 1.2, tissue.n_links)
    C, sigma = params.relaxation_rate, params.sigma
    taus = []
    for eps in (0.01, 0.05, 0.2):
        tau = relaxation_window(tissue, params, eps)
        x = -math.expm1(-C * tau)
        dell = np.abs(tissue.rest_length - params.d0) * x + math.sqrt(sigma / (2 * C) * x * (2 - x))
        worst = float(np.max(np.expm1(tissue.k3 * dell / tissue.f_star)))
        assert worst == pytest.approx(eps, rel=1e-6)  # the binding link's predicted change is eps
        taus.append(tau)
    assert taus[0] < taus[1] < taus[2]


def test_exclusion_blocks_neighbourhoods_and_caps_the_budget(sheet):
    a, b = (int(x) for x in sheet.links[0])
    assert set(Exclusion(sheet, 0, 1.0).region(a, b)) == {a, b}
    one = Exclusion(sheet, 1, 1.0).region(a, b)
    neighbours = set(sheet.links[(sheet.links == a).any(1) | (sheet.links == b).any(1)].ravel())
    assert set(one) == neighbours
    ex = Exclusion(sheet, 1, 1.0)
    assert ex.admit(a, b, first=True)
    c = next(int(x) for x in one if x not in (a, b))
    far = int(np.argmax(np.linalg.norm(sheet.positions - sheet.positions[a], axis=1)))
    assert not ex.admit(c, far, first=False)  # touches the first event's neighbourhood
    assert ex.admit(far, far, first=False)
    assert not ex.full
    tight = Exclusion(sheet, 1, 1.5 * len(one) / sheet.n_particles)
    assert tight.admit(a, b, first=True) and tight.full  # the first event is always taken; a second would overfill
    other = len(Exclusion(sheet, 1, 1.0).region(far, far))
    # room for one more of the mean size after the first event, not after the second
    limit = 2 * len(one) + 0.5 * (1.5 * (len(one) + other) - 2 * len(one))
    roomy = Exclusion(sheet, 1, limit / sheet.n_particles)
    assert roomy.admit(a, b, first=True) and not roomy.full
    assert roomy.admit(far, far, first=False) and roomy.full


@pytest.mark.parametrize("bad", [0.0, -0.1, 1.5, True, float("nan")])
def test_bad_leap_is_refused(sheet, bad):
    with pytest.raises(ValueError, match="leap"):
        Plasticity().run(sheet, until=1.0, leap=bad, progress=False)


def test_unknown_conflict_rule_is_refused(sheet):
    with pytest.raises(ValueError, match="leap_conflicts must be 'end' or 'defer', got 'skip'"):
        Plasticity().run(sheet, until=1.0, leap=0.2, leap_conflicts="skip", progress=False)


def test_deferred_conflicts_make_larger_windows_and_catch_up(sheet):
    big = et.random_sheet(600, seed=4)
    end = leap_run(big, until=1.0, leap=0.3, leap_hops=2, leap_conflicts="end")
    defer = leap_run(big, until=1.0, leap=0.3, leap_hops=2, leap_conflicts="defer")
    assert defer.n_events / defer.n_steps > 1.3 * end.n_events / end.n_steps  # not ended at the first conflict
    t = defer.events["time"]
    assert np.all(np.diff(t) >= 0) and t[-1] <= defer.time == 1.0
    # the catch-up events of a window are logged at its start, the previous window's last event time
    last_of_window = defer.events["iterations"] > 0
    starts = set(t[last_of_window].tolist())
    caught = np.flatnonzero(~last_of_window & np.isin(t, list(starts)))
    assert len(caught) > 0
    assert np.all(np.diff(end.events["time"]) > 0)  # no catch-up without deferral: every event has its own time


def test_catch_up_fires_a_candidate_with_the_probability_of_its_lost_time():
    rng = np.random.default_rng(5)
    n = 40000
    lag = np.where(np.arange(n) % 2 == 0, 0.5, 0.0)  # even particles lost 0.5 s
    ends = np.stack([np.arange(n), np.roll(np.arange(n), -1)], axis=1)[::2]  # (even, odd): lag 0.5 each
    rates = np.full(len(ends), 2.0)
    rates[:10] = 0.0  # a zero rate never fires (and draws nothing)
    index, early = catch_up(lag, ends, rates, rng)
    p = -math.expm1(-2.0 * 0.5)
    k = len(ends) - 10
    assert abs(len(index) - p * k) < 5 * math.sqrt(k * p * (1 - p))
    assert index.min() >= 10 and np.all((early > 0) & (early < 0.5))
    # the firing times within the lost time are those of a first arrival, truncated: mean below uniform's
    assert float(np.mean(0.5 - early)) == pytest.approx((1 / 2.0 - 0.5 * math.exp(-1.0) / p), rel=0.05)
    none, _ = catch_up(np.zeros(n), ends, rates, rng)
    assert len(none) == 0


def test_exclusion_lags_are_the_time_since_each_particle_was_blocked(sheet):
    ex = Exclusion(sheet, 1, 1.0)
    a, b = (int(x) for x in sheet.links[0])
    far = int(np.argmax(np.linalg.norm(sheet.positions - sheet.positions[a], axis=1)))
    assert ex.admit(a, b, first=True, time=1.0) and ex.admit(far, far, first=False, time=1.5)
    lag = ex.lags(2.0)
    assert lag[a] == lag[b] == pytest.approx(1.0) and lag[far] == pytest.approx(0.5)
    assert np.all(lag[~ex.blocked] == 0) and ex.conflicts(a, far) and not ex.conflicts(*np.flatnonzero(~ex.blocked)[:2])


@pytest.mark.parametrize("conflicts", ["end", "defer"])
def test_divisions_are_applied_singly_in_leap_mode(sheet, conflicts):
    events = [*builtin_events(), et.Division(0.02)]
    run = Plasticity(PlasticityParams(), events=events).run(sheet, until=2.0, seed=3, progress=False, leap=1.0,
                                                            leap_hops=1, leap_conflicts=conflicts)
    code = next(c for c, name in run.event_names.items() if name == et.Division.name)
    kinds = run.events["kind"]
    divisions = int(np.sum(kinds == code))
    assert divisions > 0 and run.tissue.n_particles == sheet.n_particles + divisions
    # a division is a step of its own: the row after it starts a new window, its row has the solve
    rows = np.flatnonzero(kinds == code)
    assert np.all(run.events["iterations"][rows] > 0)
    assert run.n_events > 2 * run.n_steps - divisions  # link events still leap


def test_a_windows_edits_in_one_go_equal_the_events_one_by_one(sheet):
    from equitissue.plasticity.protocol import Context, default_link_rule
    holey = sheet.copy()
    holey.remove_links(np.arange(0, 90, 3))  # gaps: Delaunay pairs without a link
    params = PlasticityParams().resolved(holey)
    ctx = Context(holey, np.zeros((holey.n_particles, 3)), 0.0, et.Loads(holey), params, default_link_rule,
                  hardened=np.arange(holey.n_particles) % 5 == 0)  # pairs 9, 2 hardened, 5 not
    rng = np.random.default_rng(0)
    for ev, picks in ((builtin_events()[0], [40, 17, 3]), (builtin_events()[1], [9, 5, 2])):
        assert len(ev.rates(ctx)) > max(picks)
        one, many = holey.copy(), holey.copy()
        singly = [ev.apply(ctx, j, one, rng) for j in picks]
        together = ev.apply_many(ctx, picks, many, rng)
        for name in FIELDS:
            assert np.array_equal(getattr(one, name), getattr(many, name)), name
        assert [(c.a, c.b, c.value) for c in singly] == [(c.a, c.b, c.value) for c in together]


def test_divisions_keep_their_rate_in_leap_mode():
    # a window is cut at a due division (it used to end before it and redraw: divisions were rarer by
    # about the number of events per window, 17 against 60 here)
    sheet = et.random_sheet(150, seed=2)
    counts = {}
    for mode, kw in (("exact", {}), ("leap", {"leap": 1.0, "leap_hops": 1})):
        n = 0
        for seed in range(12):
            events = [*builtin_events(), et.Division(0.02)]
            run = Plasticity(PlasticityParams(), events=events).run(sheet, until=1.5, seed=seed, progress=False, **kw)
            code = next(c for c, name in run.event_names.items() if name == et.Division.name)
            n += int(np.sum(run.events["kind"] == code))
            if mode == "leap":
                assert run.n_events > 2 * run.n_steps - n  # the link events still leap
        counts[mode] = n
    assert counts["exact"] > 40  # enough for the comparison (Poisson sd ~ sqrt(n))
    assert abs(counts["leap"] - counts["exact"]) < 4 * math.sqrt(counts["exact"]), counts


def test_a_window_is_cut_at_the_earliest_fixed_time_before_its_next_draw():
    from equitissue.plasticity.engine import _cut
    inf = math.inf
    # nothing before the draw at 1.0: no cut
    assert _cut(1.0, 0.5, due=2.0, end=3.0, until=None, change_at=None, max_wait=None) is None
    # the due event of another type comes first: the window is cut there and it follows
    assert _cut(1.0, 0.5, due=0.8, end=0.9, until=None, change_at=None, max_wait=None) == (0.8, None, True)
    # the window's length comes first: cut there, nothing follows
    assert _cut(1.0, 0.5, due=inf, end=0.9, until=None, change_at=None, max_wait=None) == (0.9, None, False)
    # the run's end wins a tie with a load change, and both are steps that follow
    assert _cut(1.0, 0.5, due=inf, end=inf, until=0.7, change_at=0.7, max_wait=None) == (
        0.7, EventKind.FINAL_ADVANCE, True)
    assert _cut(1.0, 0.5, due=inf, end=inf, until=None, change_at=0.6, max_wait=None) == (
        0.6, EventKind.LOAD_CHANGE, True)
    # a wait longer than max_wait: cut at t + max_wait, as a capped wait
    assert _cut(1.0, 0.5, due=inf, end=inf, until=None, change_at=None, max_wait=0.2) == (
        0.7, EventKind.CAPPED_WAIT, False)


@pytest.mark.parametrize("conflicts", ["end", "defer"])
def test_leap_windows_stop_at_a_load_change_and_the_run_end(sheet, conflicts):
    pull = et.scenes.uniaxial(sheet, force=0.2 * et.force_unit(sheet))
    run = Plasticity(PlasticityParams()).run(sheet, [(0.0, et.Loads(sheet)), (1.0, pull)], until=2.0, seed=3,
                                             progress=False, leap=1.0, leap_hops=1, leap_conflicts=conflicts)
    ev = run.events
    changes = np.flatnonzero(ev["kind"] == EventKind.LOAD_CHANGE)
    assert len(changes) == 1 and ev["time"][changes[0]] == 1.0
    assert np.all(ev["time"][: changes[0]] <= 1.0) and np.all(ev["time"][changes[0]:] >= 1.0)
    assert run.time == 2.0 and ev["kind"][-1] == EventKind.FINAL_ADVANCE and ev["time"][-1] == 2.0
    assert run.n_events > 2 * run.n_steps - 2  # still leaping


def test_large_windows_start_from_the_kept_factor():
    """Windows of more link changes than the Woodbury correction takes: their first Newton step is by CG
    on the kept factor (one factorisation fewer per window), and the run reaches the same states."""
    big = et.random_sheet(600, seed=4)
    runs = {}
    for stale in (False, True):
        fast = PlasticityParams(removal_rate=0.5, insertion_rate=15.0, stale_steps=stale)  # 30x the paper's rates
        runs[stale] = Plasticity(fast).run(big, seed=3, progress=False, leap=1.0, leap_hops=1, until=1.0)
    plain, stale = runs[False], runs[True]
    assert plain.n_events / plain.n_steps > 16  # windows beyond max_links
    assert plain.stats["stale_steps_per_step"] == 0 < stale.stats["stale_steps_per_step"]
    assert stale.stats["factorizations_per_step"] < plain.stats["factorizations_per_step"] - 0.3
    assert np.all(stale.events["residual"] <= PlasticityParams().tol)
    assert np.array_equal(plain.events["kind"], stale.events["kind"])
    np.testing.assert_allclose(stale.tissue.positions, plain.tissue.positions, atol=1e-6)


@pytest.mark.parametrize("hops", [0, 1, 2, 3])
def test_region_is_the_ball_of_link_hops(hops):
    """Exclusion.region against breadth-first distances on the link graph (scipy), sorted and unique."""
    from scipy.sparse.csgraph import shortest_path

    sheet = et.random_sheet(200, seed=3)
    ex = Exclusion(sheet, hops, 1.0)
    rng = np.random.default_rng(1)
    for a, b in [*sheet.links[rng.integers(0, sheet.n_links, 20)], (7, 7)]:
        dist = shortest_path(sheet.adjacency(), unweighted=True, indices=[a, b]).min(axis=0)
        region = ex.region(a, b)
        assert region.dtype == np.int64 and np.all(np.diff(region) > 0)
        np.testing.assert_array_equal(region, np.flatnonzero(dist <= hops))
