"""Arclength continuation (``et.continuation``, ``et.Path``): limit points, bifurcations, branches.

References are derived independently of the continuation: the limit load of a two-bar
(von Mises) truss in closed form, the Euler load of a one-link column in closed form, and
the critical strain of a compressed 3D sheet from a scan of the lowest eigenvalue of
``et.stiffness_matrix`` along Newton equilibria.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import brentq

import equitissue as et

H = 0.3  # apex height of the truss (half-span 1)


def truss() -> et.Tissue:
    """Two bars (k1 = k2 = 0: pure stretching) from supports at x = -1, 1 to an apex at height H."""
    return et.Tissue([[-1.0, 0, 0], [0, H, 0], [1.0, 0, 0]], [[0, 1], [1, 2]], k1=0.0, k2=0.0, k3=1.0)


def truss_loads(t):
    return lambda s: et.Loads(t).fix([0, 2]).add_force(1, [0.0, -s, 0.0])


def truss_limit() -> tuple[float, float]:
    """Closed form: P(y) = 2 k3 y (L0 / sqrt(1 + y^2) - 1) has its maximum where
    (1 + y^2)^(3/2) = L0, i.e. y* = sqrt(L0^(2/3) - 1), P* = 2 k3 (L0^(2/3) - 1)^(3/2)."""
    L0 = np.sqrt(1.0 + H * H)
    return 2.0 * (L0 ** (2 / 3) - 1.0) ** 1.5, np.sqrt(L0 ** (2 / 3) - 1.0)


K1 = 0.1


def column() -> et.Tissue:
    """One link along x, its first end clamped, the second pushed back along -x by a dead force."""
    return et.Tissue([[0.0, 0, 0], [1.0, 0, 0]], [[0, 1]], k1=K1, k2=0.0, k3=1.0)


def column_loads(t):
    return lambda s: et.Loads(t).fix(0).lock_rotation(0).add_force(1, [-s, 0.0, 0.0])


def euler_load() -> float:
    """Pi = k1 (1 - cos phi) + k3/2 (d - 1)^2 + P d cos phi (end B free to rotate): the straight
    state loses stiffness in phi when P d = k1 with d = 1 - P / k3, so P_c = (1 - sqrt(1 - 4 k1)) / 2."""
    return (1.0 - np.sqrt(1.0 - 4.0 * K1)) / 2.0


def max_residual(path, loads_at) -> float:
    """Largest net force/torque over every recorded state (paper-form forces, independent of the kernels)."""
    worst = 0.0
    for s, state in zip(path.parameter, path.states, strict=True):
        F, M = et.forces(state, loads_at(s))
        worst = max(worst, np.abs(F).max(), np.abs(M).max())
    return worst


def test_snap_through_limit_loads_match_the_closed_form():
    t = truss()
    loads_at = truss_loads(t)
    path = et.continuation(t, loads_at, 0.0, 0.02, planar=True, progress=False)
    p_star, y_star = truss_limit()
    assert path.message == "reached stop" and path.parameter[-1] == 0.02
    assert len(path.limit_points) == 2 and len(path.bifurcations) == 0
    first, second = path.limit_points
    assert path.parameter[first] == pytest.approx(p_star, rel=1e-6)
    assert path.parameter[second] == pytest.approx(-p_star, rel=1e-6)
    # default measure: the apex's displacement along the load (-y), H - y* at the limit point
    assert path.measure[first] == pytest.approx(H - y_star, abs=1e-3)
    assert path.stable[:first].all() and (path.negative_modes[first:second] == 1).all()
    assert path.stable[second:].all()
    assert max_residual(path, loads_at) < 1e-9


def test_symmetric_bifurcation_at_the_euler_load_and_both_branches():
    t = column()
    loads_at = column_loads(t)
    path = et.continuation(t, loads_at, 0.0, 0.2, planar=True, progress=False)
    assert len(path.bifurcations) == 1 and len(path.limit_points) == 0
    i = int(path.bifurcations[0])
    assert path.parameter[i] == pytest.approx(euler_load(), rel=1e-4)
    assert path.stable[:i].all() and not path.stable[i + 1:].any()
    up, down = path.branch(i, max_points=12)
    for branch in (up, down):
        assert max_residual(branch, loads_at) < 1e-9
        d = np.array([np.linalg.norm(s.positions[1] - s.positions[0]) for s in branch.states])
        # off the straight branch, equilibrium in phi needs P d = k1 (sin phi != 0)
        assert np.abs(branch.parameter[1:] * d[1:] - K1).max() < 1e-8
    y_up = np.array([s.positions[1, 1] for s in up.states[1:]])
    y_down = np.array([s.positions[1, 1] for s in down.states[1:]])
    assert (y_up > 0).all() and (y_down < 0).all()
    n = min(len(y_up), len(y_down))
    assert np.allclose(y_up[:n], -y_down[:n], atol=1e-8)


def lowest_eigenvalue(t, strain: float) -> float:
    """Lowest eigenvalue of the 3D stiffness matrix at the flat Newton equilibrium of a compression."""
    loads = et.scenes.stretch(t, -strain)
    result = et.equilibrate(t, loads, planar=False, stability=False)
    assert result.converged
    K, _ = et.stiffness_matrix(result.tissue, loads, planar=False)
    return float(np.linalg.eigvalsh(K.toarray())[0])


def test_sheet_critical_strain_matches_the_eigenvalue_scan():
    t = et.triangular_sheet(12, 5, k1=0.01, k2=0.01)
    loads_at = lambda s: et.scenes.stretch(t, -s)  # noqa: E731 - compression strain s
    path = et.continuation(t, loads_at, 0.0, 0.012, planar=False, progress=False)
    grid = np.linspace(0.001, 0.012, 12)
    lam = np.array([lowest_eigenvalue(t, e) for e in grid])
    k = int(np.flatnonzero(lam < 0)[0])
    scanned = brentq(lambda e: lowest_eigenvalue(t, e), grid[k - 1], grid[k], xtol=1e-10)
    assert len(path.bifurcations) >= 1
    assert path.parameter[path.bifurcations[0]] == pytest.approx(scanned, rel=1e-4)
    assert path.stable[: path.bifurcations[0]].all()


def test_superlu_counts_the_inertia_too():
    t = column()
    path = et.continuation(t, column_loads(t), 0.0, 0.2, planar=True, linear_solver="superlu", progress=False)
    assert len(path.bifurcations) == 1
    assert path.parameter[path.bifurcations[0]] == pytest.approx(euler_load(), rel=1e-4)


def test_stable_only_stops_where_stability_is_lost():
    t = column()
    path = et.continuation(t, column_loads(t), 0.0, 0.2, planar=True, stable_only=True, progress=False)
    assert "stable_only" in path.message and not path.stable[-1] and path.stable[:-1].sum() >= len(path) - 2


def test_save_load_round_trip_and_branch_needs_the_loads(tmp_path):
    t = column()
    loads_at = column_loads(t)
    path = et.continuation(t, loads_at, 0.0, 0.2, planar=True, progress=False)
    back = et.Path.load(path.save(tmp_path / "path.npz"))
    for name in ("parameter", "measure", "negative_modes", "bifurcations", "limit_points", "stable"):
        assert np.array_equal(getattr(back, name), getattr(path, name)), name
    assert np.array_equal(back.states[3].positions, path.states[3].positions)
    assert np.allclose(back.states[-1].orientations, path.states[-1].orientations, atol=1e-15)
    i = int(back.bifurcations[0])
    with pytest.raises(ValueError, match="loads_at"):
        back.branch(i)
    (up,) = back.branch(i, directions=(1,), loads_at=loads_at, max_points=4)
    assert up.states[-1].positions[1, 1] > 0 and len(up) == 5


def test_plot_path_draws_stable_solid_and_unstable_dashed():
    matplotlib = pytest.importorskip("matplotlib")
    matplotlib.use("Agg")
    t = column()
    path = et.continuation(t, column_loads(t), 0.0, 0.2, planar=True, progress=False)
    ax = et.plot.path(path)
    styles = {line.get_linestyle() for line in ax.get_lines()}
    assert "-" in styles and "--" in styles


def test_bad_inputs_give_clear_errors():
    t = column()
    loads_at = column_loads(t)
    with pytest.raises(ValueError, match="start and stop must differ"):
        et.continuation(t, loads_at, 0.1, 0.1)
    with pytest.raises(ValueError, match="points away from stop"):
        et.continuation(t, loads_at, 0.0, 0.1, step=-0.01)
    with pytest.raises(ValueError, match="max_points"):
        et.continuation(t, loads_at, 0.0, 0.1, max_points=1)
    with pytest.raises(ValueError, match="stop must be a finite number"):
        et.continuation(t, loads_at, 0.0, np.nan)
    with pytest.raises(TypeError, match="not Loads"):
        et.continuation(t, lambda s: None, 0.0, 0.1)
    with pytest.raises(TypeError, match="loads_at must be a callable"):
        et.continuation(t, et.Loads(t), 0.0, 0.1)
    with pytest.raises(ValueError, match="direct linear solver"):
        et.continuation(t, loads_at, 0.0, 0.1, linear_solver="amg", planar=True)

    def switching(s):
        loads = loads_at(s)
        return loads.fix(1, "y") if s > 0.05 else loads

    with pytest.raises(ValueError, match="constrains other unknowns"):
        et.continuation(t, switching, 0.0, 0.1, planar=True, progress=False)


def test_free_body_under_dead_loads_matches_equilibrate_and_refuses_an_unloaded_start():
    t = et.random_sheet(60, seed=0, k1=0.01, k2=0.01)
    loads_at = lambda s: et.scenes.uniaxial(t, s * et.force_unit(t))  # noqa: E731 - a free sheet in tension
    path = et.continuation(t, loads_at, 0.1, 1.0, planar=True, progress=False)
    direct = et.equilibrate(t, loads_at(1.0))
    assert path.stable.all() and path.parameter[-1] == 1.0
    assert np.abs(path.states[-1].positions - direct.tissue.positions).max() < 1e-8  # same gauge
    with pytest.raises(ValueError, match="carries no load"):
        et.continuation(t, loads_at, 0.0, 1.0, planar=True, progress=False)


def test_points_whose_corrector_fails_are_never_recorded():
    t = truss()
    loads_at = truss_loads(t)
    # one corrector iteration allowed and long steps: most predictions cannot be corrected in time
    path = et.continuation(t, loads_at, 0.0, 0.02, step=0.005, max_corrector=1, max_points=60, planar=True,
                           progress=False)
    assert max_residual(path, loads_at) < 1e-9
    assert (path.iterations <= 1).all() and len(path) == 60  # tiny steps, each corrected in one iteration


def test_skipped_factorisations_find_the_same_critical_points():
    """inertia_every > 1: points between counted ones keep the previous factorisation; a change of the
    inertia seen at a counted point is traced back to the skipped points and located as with 1."""
    t = et.triangular_sheet(12, 5, k1=0.01, k2=0.01)
    loads_at = lambda s: et.scenes.stretch(t, -s)  # noqa: E731
    every = et.continuation(t, loads_at, 0.0, 0.012, step=0.0001, planar=False, progress=False, inertia_every=1)
    skip = et.continuation(t, loads_at, 0.0, 0.012, step=0.0001, planar=False, progress=False, inertia_every=6)
    assert (every.factorizations[1:] >= 1).all() and (skip.factorizations == 0).sum() >= len(skip) // 3
    assert len(skip.bifurcations) == len(every.bifurcations) >= 2
    np.testing.assert_allclose(skip.parameter[skip.bifurcations], every.parameter[every.bifurcations], rtol=1e-4)
    for path in (every, skip):  # the inertia per point is the one an eigenvalue scan gives (located points,
        for i in set(range(0, len(path), 3)) - set(path.bifurcations):  # eigenvalue ~1e-10 there, left out)
            lam = np.linalg.eigvalsh(et.stiffness_matrix(path.states[i], loads_at(path.parameter[i]),
                                                         planar=False)[0].toarray())
            assert path.negative_modes[i] == int((lam < -1e-9).sum()), (i, path.parameter[i])
