"""Leap mode (equitissue.plasticity.leap): windows of events, their bounds, checkpoints and resume."""

from __future__ import annotations

import math

import numpy as np
import pytest

import equitissue as et
from equitissue.plasticity import EventKind, Plasticity, PlasticityParams, builtin_events
from equitissue.plasticity.leap import Exclusion, relaxation_window
from equitissue.plasticity.state import read_targets

FIELDS = et.Tissue.FIELDS


@pytest.fixture(scope="module")
def sheet():
    return et.random_sheet(150, seed=2)


def leap_run(sheet, **kw):
    return Plasticity(PlasticityParams()).run(sheet, seed=3, progress=False, leap=1.0, leap_hops=1, **kw)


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


def test_resume_in_leap_mode_is_bit_identical(sheet, tmp_path):
    full = leap_run(sheet, events=120)
    ck = tmp_path / "ck.npz"
    leap_run(sheet, events=60, checkpoint=ck)
    stored = read_targets(ck)
    assert stored.leap == 1.0 and stored.leap_hops == 1  # the mode is kept for the resume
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
    tight = Exclusion(sheet, 1, 1.0 / sheet.n_particles)
    assert tight.admit(a, b, first=True)  # the first event is always taken
    assert not tight.admit(far, far, first=False)  # over the budget


@pytest.mark.parametrize("bad", [0.0, -0.1, 1.5, True, float("nan")])
def test_bad_leap_is_refused(sheet, bad):
    with pytest.raises(ValueError, match="leap"):
        Plasticity().run(sheet, until=1.0, leap=bad, progress=False)


def test_divisions_are_applied_singly_in_leap_mode(sheet):
    events = [*builtin_events(), et.Division(0.02)]
    run = Plasticity(PlasticityParams(), events=events).run(sheet, until=2.0, seed=3, progress=False, leap=1.0,
                                                            leap_hops=1)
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
