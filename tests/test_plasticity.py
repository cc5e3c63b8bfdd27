"""The plasticity layer: rates, Gillespie statistics, rest-length process,
reproducibility, failure handling, and fast versions of Figs. 5-7."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

import equitissue as et
from equitissue.plasticity import (
    EVENT_KINDS,
    EventKind,
    Plasticity,
    PlasticityError,
    PlasticityParams,
    advance_rest_lengths,
    bell_force,
    insertion_candidates,
    insertion_rates,
    pinned_blas_threads,
    removal_rates,
)
from equitissue.plasticity.observers import Observers


def stretched(n: int = 100, force: float = 3.2, seed: int = 0):
    sheet = et.random_sheet(n, seed=seed)
    with pinned_blas_threads(1):
        return et.equilibrate(sheet, et.scenes.uniaxial(sheet, force=force * et.force_unit(sheet))).tissue


def pair_tissue(d: float = 1.0, ell: float = 1.2) -> et.Tissue:
    return et.Tissue([[0, 0, 0], [d, 0, 0]], [[0, 1]], rest_length=[ell], f_star=0.5)


# ----------------------------------------------------------------------- rates
def test_bell_force_rules():
    compressed = pair_tissue(d=1.0, ell=1.2)
    F, ok = bell_force(compressed, "axial")
    assert F[0] == pytest.approx(-0.2) and ok[0]
    F, ok = bell_force(compressed, "magnitude")
    assert F[0] == pytest.approx(0.2) and ok[0]
    F, ok = bell_force(compressed, "reference")
    assert F[0] == pytest.approx(0.2) and not ok[0]
    with pytest.raises(ValueError):
        bell_force(compressed, "other")


@pytest.mark.parametrize("rule", ["axial", "magnitude", "reference"])
def test_removal_rate_is_bell_rule(rule):
    t = pair_tissue(d=1.5, ell=1.2)  # stretched: all rules give F = 0.3
    p = PlasticityParams(force_rule=rule, alpha=0.5, polarity=(1, 1, 0))
    rates, F = removal_rates(t, p)
    expected = p.removal_rate * math.exp(0.3 / 0.5) * (1 - 0.5 * 0.5)  # (u.p)^2 = 1/2
    assert F[0] == pytest.approx(0.3) and rates[0] == pytest.approx(expected)


def test_reference_rule_never_removes_compressed_links():
    rates, _ = removal_rates(pair_tissue(d=1.0, ell=1.2), PlasticityParams(force_rule="reference"))
    assert rates[0] == 0.0


def test_insertion_candidates_and_rates():
    sheet = et.random_sheet(60, seed=2)
    p = PlasticityParams().resolved(sheet)
    assert len(insertion_candidates(sheet, p)) == 0  # every Delaunay pair < d_max is linked
    sheet.remove_links([0, 1, 2])
    cand = insertion_candidates(sheet, p)
    assert len(cand) == 3
    rates, d = insertion_rates(sheet, cand, p)
    assert np.allclose(rates, p.insertion_rate * (1 - d / p.d_max))
    iso = replace_alpha(p, 1.0, (0, 1, 0))
    u = (sheet.positions[cand[:, 1]] - sheet.positions[cand[:, 0]]) / d[:, None]
    assert np.allclose(insertion_rates(sheet, cand, iso)[0], rates * u[:, 1] ** 2)


def replace_alpha(p, alpha, polarity):
    from dataclasses import replace

    return replace(p, alpha=alpha, polarity=polarity)


def test_crossing_candidates_are_rejected():
    # a near-square with its four sides linked and the non-Delaunay diagonal:
    # the Delaunay diagonal is a candidate only without crossing rejection
    pos = np.array([[0, 0, 0], [1, 0, 0], [1.05, 1, 0], [0, 1, 0]], float)
    pairs = et.build.delaunay_links(pos, 2.0)
    delaunay_diag = [d for d in ([0, 2], [1, 3]) if d in pairs.tolist()][0]
    other = [1, 3] if delaunay_diag == [0, 2] else [0, 2]
    t = et.Tissue(pos, [[0, 1], [1, 2], [2, 3], [3, 0], other])
    p = PlasticityParams().resolved(t)
    assert insertion_candidates(t, replace_reject(p, False)).tolist() == [delaunay_diag]
    assert len(insertion_candidates(t, p)) == 0


def replace_reject(p, flag):
    from dataclasses import replace

    return replace(p, reject_crossing=flag)


def test_rest_lengths_follow_the_exact_ou_transition():
    rng = np.random.default_rng(0)
    ell = np.full(40000, 2.0)
    C, sigma, tau, d0 = 0.5, 0.1, 1.0, 1.0
    out = advance_rest_lengths(ell, tau, d0, C, sigma, rng)
    mean = d0 + (2.0 - d0) * math.exp(-C * tau)
    var = sigma / (2 * C) * (1 - math.exp(-2 * C * tau))
    assert out.mean() == pytest.approx(mean, abs=4 * math.sqrt(var / len(ell)))
    assert out.var() == pytest.approx(var, rel=0.03)
    two = advance_rest_lengths(advance_rest_lengths(ell, tau / 2, d0, C, sigma, rng), tau / 2, d0, C, sigma, rng)
    assert stats.ks_2samp(out, two).pvalue > 1e-3  # the transition composes (exactness)


def test_default_noise_gives_five_percent_spread():
    p = PlasticityParams().resolved(et.random_sheet(30, seed=0))
    assert math.sqrt(p.sigma / (2 * p.relaxation_rate)) == pytest.approx(0.05 * p.d0)


# -------------------------------------------------------------------- gillespie
def test_waiting_times_are_exponential_with_the_total_rate():
    sheet = et.random_sheet(49, seed=1)
    run = Plasticity(PlasticityParams(max_wait=None)).run(sheet, events=400, seed=5,
                                                          observe=Observers(positions=False))
    ev = run.events
    waits = np.diff(np.concatenate([[0.0], ev["time"]])) * ev["rate_total"]
    assert np.all(ev["kind"] <= 1)
    assert stats.kstest(waits, "expon").pvalue > 1e-3
    assert abs(waits.mean() - 1) < 4 / math.sqrt(len(waits))


def test_capped_waits_advance_rest_lengths_without_events():
    t = et.triangular_sheet(4, 4)
    p = PlasticityParams(removal_rate=1e-3, max_wait=1.0)
    run = Plasticity(p).run(t, until=5.0, seed=0, observe=Observers(positions=False))
    assert run.n_events == 0 and (run.events["kind"] == 2).sum() == 4 and run.events["kind"][-1] == 3
    assert run.time == 5.0 and not np.array_equal(run.tissue.rest_length, t.rest_length)


def test_event_kinds_are_stored_as_integers_and_the_final_tissue_in_the_save_format(tmp_path):
    assert EVENT_KINDS == {0: "removal", 1: "insertion", 2: "capped_wait", 3: "final_advance", 4: "load_change"}
    assert EVENT_KINDS == {int(k): k.label for k in EventKind}
    t = et.triangular_sheet(4, 4)
    run = Plasticity(PlasticityParams(removal_rate=1e-3)).run(t, until=3.0, seed=0, out=tmp_path,
                                                               observe=Observers(positions=False))
    assert run.events["kind"].dtype == np.int8
    assert [EventKind(k) for k in run.events["kind"]] == [EventKind.CAPPED_WAIT] * 2 + [EventKind.FINAL_ADVANCE]
    saved = et.io.load(tmp_path / "tissue.npz")
    for k in et.Tissue.FIELDS:
        assert np.array_equal(getattr(saved["tissue"], k), getattr(run.tissue, k)), k
    assert np.array_equal(saved["loads"].free_translation, run.loads.free_translation)
    assert saved["meta"]["seed"] == 0 and PlasticityParams.from_json(saved["meta"]["params"]) == run.params


def test_same_seed_same_trajectory_other_seed_differs():
    t, loads = stretched(64, 2.0), None
    loads = et.scenes.clamp(t)
    runs = [Plasticity().run(t, loads, events=40, seed=s, observe=Observers(interval=0.2)) for s in (3, 3, 4)]
    for k in runs[0].samples:
        assert np.array_equal(runs[0].samples[k], runs[1].samples[k], equal_nan=True)
    assert not np.array_equal(runs[0].samples["positions"][-1], runs[2].samples["positions"][-1])


# --------------------------------------------------------------------- failures
def test_failed_equilibration_stops_with_checkpoint(tmp_path):
    sheet = et.random_sheet(49, seed=1)
    with pytest.raises(PlasticityError, match="Newton did not converge") as info:
        Plasticity(PlasticityParams(max_iter=1)).run(sheet, events=10, seed=0, checkpoint=tmp_path / "ck.npz")
    err = info.value
    assert err.checkpoint == tmp_path / "ck.npz" and err.checkpoint.exists() and err.event == 0
    assert err.result.n_steps == 0
    with pytest.raises(PlasticityError):  # the same step fails again on resume
        Plasticity.resume(err.checkpoint)


def test_rupture_of_a_loaded_sample_is_reported():
    t = et.Tissue([[0, 0, 0], [1, 0, 0]], [[0, 1]])
    loads = et.Loads(t).add_force([0], [-0.1, 0, 0]).add_force([1], [0.1, 0, 0])
    with pytest.raises(PlasticityError, match="no equilibrium"):
        Plasticity().run(t, loads, events=5, seed=0)


# ---------------------------------------------------------------- fast physics
def test_relaxation_held_force_decays_and_single_events_are_cheap():
    """Fig. 5 in small: the clamps' force decays; re-equilibration after one
    event takes few iterations and mostly no new factorisation (warm start,
    kept pattern, chord steps from the kept factor)."""
    t = stretched(100, 3.2)
    run = Plasticity().run(t, et.scenes.clamp(t), until=30.0, seed=1, observe=Observers(interval=1.0))
    held = run.samples["group_force"][:, 1, 0]
    assert held[0] > 0 and held[-5:].mean() < 0.6 * held[0]
    assert run.stats["newton_iterations_per_step"] < 8
    assert run.stats["factorizations_per_step"] < 1.0
    assert run.stats["pattern_rebuilds"] < 0.05 * run.n_steps
    ratio = run.samples["link_length_par"] / run.samples["link_length_perp"]
    assert ratio[0] > 1.05 and abs(ratio[-5:].mean() - 1) < 0.5 * (ratio[0] - 1)


def test_creep_strain_increases_under_constant_load():
    """Fig. 6 in small: constant uniaxial load, hardened (rotation-locked,
    stiffer-F*) edges; the sample keeps extending."""
    t = stretched(100, 3.2)
    loads = et.scenes.uniaxial(t, force=3.2 * et.force_unit(t))
    low, high = et.scenes.stripes(t)
    edges = np.concatenate([low, high])
    loads.lock_rotation(edges)
    try:
        run = Plasticity().run(t, loads, until=20.0, seed=2, hardened=edges, observe=Observers(interval=1.0))
    except PlasticityError as err:  # ruptured: still must have crept first
        run = err.result
    strain = run.samples["strain"]
    assert len(strain) > 5 and strain[-1] > strain[0] + 0.05
    links = run.tissue.links
    hard = np.isin(links, edges).any(axis=1)
    assert np.allclose(run.tissue.f_star[hard], 10 * run.tissue.f_star[~hard][0])


@pytest.mark.parametrize("axis", [0, 1])
def test_active_intercalation_is_convergent_extension(axis):
    """Fig. 7 in small (alpha = 1): links along p form, links across p break.
    The sheet converges along p and extends across it (see studies/RESULTS.md, Fig. 7)."""
    sheet = et.random_sheet(144, seed=3)
    p = [0.0, 0.0, 0.0]
    p[axis] = 1.0
    run = Plasticity(PlasticityParams(alpha=1.0, polarity=tuple(p))).run(
        sheet, events=600, seed=4, observe=Observers(interval=10.0))
    pos = run.samples["positions"]
    spread = lambda x: (x[:, :2] - x[:, :2].mean(0)).std(0)  # noqa: E731
    change = spread(pos[-1]) / spread(pos[0])
    assert change[axis] < 0.97 and change[1 - axis] > 1.03


def test_free_sheet_does_not_drift():
    """Gauge of free samples: no net translation or rotation (overdamped relaxation)."""
    sheet = et.random_sheet(64, seed=2)
    run = Plasticity().run(sheet, events=150, seed=1, observe=Observers(interval=1.0))
    x0, x1 = sheet.positions, run.tissue.positions
    assert np.allclose(x1.mean(0), x0.mean(0), atol=1e-10)
    rho = x0 - x0.mean(0)
    spin = np.cross(rho, x1 - x0).sum(0)[2] / (rho**2).sum()  # mean rigid rotation (rad)
    assert abs(spin) < 5e-3  # only particle rotations (bending) carry the balancing "spin"
    free = Plasticity(PlasticityParams(remove_rigid_motion=False)).run(sheet, events=150, seed=1)
    assert np.linalg.norm(free.tissue.positions.mean(0) - x0.mean(0)) > 1e-6
