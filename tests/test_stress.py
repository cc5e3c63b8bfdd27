"""Numerical stress tests: a parameter grid of scenes and difficult geometries.

The default run takes a fast subset; ``pytest -m stress`` runs the full grid
(k1/k3 and k2/k3 in {1e-6, 1e-4, 1e-2, 1, 1e2}, loads 0.1 to 10 F0, the
paper's three scenes, 20 seeds: 4500 cases) and the grid of the hard scenes
(the same stiffnesses and load levels: dead compression of the free sheet,
displacement-controlled compression of a 3D sheet, large displacement-
controlled shear, large plate bending; 4 seeds: 1200 cases). Every case
must either converge to tol or return ``converged=False`` with a reason;
never NaN/Inf; never a result marked converged whose residual, recomputed
independently with the hand-written ``forces()``, exceeds tol; and never a
saddle reported as stable: the stability report of every converged case is
checked against the dense eigenvalues of its stiffness matrix. No silent branch jump either
(both grids' scenes, seed 0: 525 cases): a direct solve that converged to a stable state off the
branch of equilibria from the start (``continuation="path"``) must say that it may have.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

import equitissue as et
from equitissue import scenes

STIFFNESS = [1e-6, 1e-4, 1e-2, 1.0, 1e2]
LOADS = [0.1, 1.0, 10.0]
SCENES = ["uniaxial", "shear", "bending"]
HARD_SCENES = ["compression", "stretch_compression", "large_shear", "large_bending"]
TOL = 1e-9

_SHEETS: dict = {}


def sheet(seed: int, k1: float, k2: float) -> et.Tissue:
    key = seed
    if key not in _SHEETS:
        _SHEETS[key] = et.random_sheet(100, seed=seed)
    base = _SHEETS[key]
    return et.Tissue(base.positions, base.links, k1=k1, k2=k2, k3=1.0)


def scene_loads(t: et.Tissue, scene: str, load: float) -> et.Loads:
    F = load * et.force_unit(t)
    if scene == "uniaxial":
        return scenes.uniaxial(t, F)
    if scene == "shear":
        return scenes.shear(t, F)
    if scene == "bending":
        return scenes.plate_bending(t, 0.1 * F)  # out-of-plane loads are 10x more effective
    if scene == "compression":  # dead compression of a free sheet: a saddle (it would turn around)
        return scenes.uniaxial(t, -0.1 * F)
    if scene == "stretch_compression":  # 0.1% to 10% displacement-controlled compression
        return scenes.stretch(t, -0.01 * load)
    if scene == "large_shear":  # shear strain 0.005 to 0.5
        return scenes.shear_displacement(t, 0.05 * load)
    return scenes.plate_bending(t, F)  # large_bending: ten times the bending scene's load


def independent_residual(result: et.Equilibrium, loads: et.Loads) -> float:
    F, M = et.forces(result.tissue, loads)
    return float(max(np.linalg.norm(F, axis=1).max(), np.linalg.norm(M, axis=1).max()))


def check_case(k1, k2, load, scene, seed) -> str:
    t = sheet(seed, k1, k2)
    loads = scene_loads(t, scene, load)
    planar = False if scene == "stretch_compression" else None
    r = et.equilibrate(t, loads, tol=TOL, max_iter=200, planar=planar)
    assert np.all(np.isfinite(r.tissue.positions)) and np.all(np.isfinite(r.tissue.orientations))
    assert np.isfinite(r.residual) and np.all(np.isfinite(r.history))
    res = independent_residual(r, loads)
    assert abs(res - r.residual) <= 1e-12 + 1e-9 * res
    if r.converged:
        assert res <= TOL, (k1, k2, load, scene, seed, res)
        check_stability_report(r, loads)
    else:
        assert r.reason is not et.Reason.CONVERGED_RESIDUAL and r.message
    return r.reason.name


def check_stability_report(r: et.Equilibrium, loads: et.Loads) -> None:
    """The report of a converged case against dense eigenvalues on the unknowns it solved."""
    assert r.stability is not None and r.stable is not None
    K, _ = et.stiffness_matrix(r.tissue, loads, planar=r.planar)
    w = np.linalg.eigvalsh(K.toarray())
    scale = max(np.abs(w).max(), 1e-300)
    negative = int((w < -1e-7 * scale).sum())
    unsure = int(((w >= -1e-7 * scale) & (w < -1e-11 * scale)).sum())  # at rounding level: either verdict
    if r.stable:
        assert negative == 0, ("saddle reported as stable", r.stability, w[:3])
    else:
        assert negative + unsure > 0, ("minimum reported as a saddle", r.stability, w[:3])


GRID = list(itertools.product(STIFFNESS, STIFFNESS, LOADS, SCENES))
HARD_GRID = list(itertools.product(STIFFNESS, STIFFNESS, LOADS, HARD_SCENES))


@pytest.mark.parametrize("k1, k2, load, scene", GRID[::7])
def test_grid_subset(k1, k2, load, scene):
    assert check_case(k1, k2, load, scene, seed=0) == "CONVERGED_RESIDUAL"


@pytest.mark.parametrize("k1, k2, load, scene", HARD_GRID[::23])
def test_hard_grid_subset_is_honest(k1, k2, load, scene):
    """Converged or an honest failure; converged cases' stability verified (check_case)."""
    assert check_case(k1, k2, load, scene, seed=0) in {r.name for r in et.Reason}


@pytest.mark.stress
def test_full_hard_grid():
    from collections import Counter

    counts: Counter = Counter()
    for case in itertools.product(STIFFNESS, STIFFNESS, LOADS, HARD_SCENES, range(4)):
        counts[(case[3], check_case(*case))] += 1
    print("hard grid outcome:", dict(counts))
    assert sum(counts.values()) == 1200


JUMP_SCENES = SCENES + HARD_SCENES


def check_branch(k1, k2, load, scene, seed=0) -> str:
    """No silent branch jump: a direct solve that converged to a stable state other than the
    equilibrium on the branch from the start (``continuation="path"``), or where that branch ends
    before the full load, must say that it may lie on another branch. Returns the outcome's name:
    ``"on_path"`` (``"on_path_warned"``: with the warning all the same), ``"flagged"`` (off the branch,
    said so), ``"unstable"`` (direct result a saddle or not converged: not claimed),
    ``"on_bifurcated_branch"`` (unwarned, on a stable branch from where the start's bifurcates:
    :func:`bifurcated`), or ``"unverified"`` (the continuation could not follow the branch, or no
    branch from its bifurcation)."""
    t = sheet(seed, k1, k2)
    loads = scene_loads(t, scene, load)
    planar = False if scene == "stretch_compression" else None
    direct = et.equilibrate(t, loads, tol=TOL, max_iter=200, planar=planar)
    path = et.equilibrate(t, loads, tol=TOL, max_iter=200, planar=planar, continuation="path")
    answered = path.converged or path.reason is et.Reason.DIVERGED_UNSTABLE_PATH
    if path.converged:
        assert path.stable and path.stats["path_reached"] == 1.0
    if not (direct.converged and direct.stable):
        return "unstable"
    if not answered:
        return "unverified"
    if path.converged and np.abs(path.tissue.positions - direct.tissue.positions).max() < 1e-6:
        return "on_path_warned" if direct.stats["indefinite_iterates"] else "on_path"  # a "may": false alarm
    if direct.stats["indefinite_iterates"] and "may lie on another branch" in direct.message:
        return "flagged"
    assert "(a bifurcation" in path.message, ("silent branch jump", k1, k2, load, scene, path.message)
    return bifurcated(t, loads, planar, direct)


def bifurcated(t, loads, planar, direct) -> str:
    """Where the start's branch bifurcates: ``"on_bifurcated_branch"`` if a stable branch from the
    bifurcation reaches the full load at the direct solve's result (connected to the start all the
    same: no jump), ``"unverified"`` if no branch from it could be followed that far; else a silent jump."""
    from equitissue.solvers.branch import PATH_STEP, scaled_loads

    def loads_at(s):
        return scaled_loads(loads, s, t.positions)

    path = et.continuation(t, loads_at, 0.0, 1.0, stable_only=True, step=PATH_STEP, tol=TOL,
                           planar=direct.planar, progress=False)
    followed = False
    for i in path.bifurcations:
        try:
            branches = path.branch(int(i), stable_only=True)
        except et.ConvergenceError:
            continue
        for b in branches:
            if b.parameter[-1] != 1.0 or not b.stable.all():
                continue
            followed = True
            end = et.equilibrate(b.states[-1], loads, tol=TOL, max_iter=200, planar=planar)
            if end.converged and np.abs(end.tissue.positions - direct.tissue.positions).max() < 1e-6:
                return "on_bifurcated_branch"
    assert not followed, ("silent branch jump past a bifurcation", path.message)
    return "unverified"


@pytest.mark.parametrize("k1, k2, load, scene, expected", [
    (1e-2, 1e-2, 10.0, "shear", "flagged"),  # past the snap-through of the soft sheet
    (1e-2, 1.0, 10.0, "stretch_compression", "flagged"),  # past buckling: the direct solve found a buckled minimum
    (1e-2, 1e-2, 1.0, "uniaxial", "on_path"),
    (1e-2, 1e-2, 10.0, "large_bending", "on_path"),
    (1.0, 1.0, 10.0, "compression", "unstable"),  # dead compression of a free sheet: a saddle, reported
    (100.0, 1.0, 10.0, "compression", "unstable")])  # stiff bending: its first step raises the residual 4x
def test_no_silent_branch_jump(k1, k2, load, scene, expected):
    assert check_branch(k1, k2, load, scene).replace("on_path_warned", "on_path") == expected


@pytest.mark.stress
def test_full_grid_has_no_silent_branch_jump():
    from collections import Counter

    counts: Counter = Counter()
    for case in itertools.product(STIFFNESS, STIFFNESS, LOADS, JUMP_SCENES):
        counts[(case[3], check_branch(*case))] += 1
    print("branch check outcome:", dict(counts))
    total = sum(counts.values())
    assert total == 525
    # where the continuation cannot follow: soft plates (k1 <= 1e-4), which it leaves flat for a large
    # deflection at tiny load and then loses (the corrector fails, or max_points), or whose branch
    # bifurcates at once with no branch from there followed (k1 = 1e-6 k2 = 1e-4 at 10 F0); nowhere else
    assert {scene for (scene, o) in counts if o == "unverified"} <= {"bending", "large_bending"}


@pytest.mark.stress
def test_full_grid():
    from collections import Counter

    counts: Counter = Counter()
    for case in itertools.product(STIFFNESS, STIFFNESS, LOADS, SCENES, range(20)):
        counts[check_case(*case)] += 1
    print("stress grid outcome:", dict(counts))
    assert sum(counts.values()) == 4500


# ---------------------------------------------------------------- geometries
def test_nearly_coincident_particles_rejected():
    pos = np.array([[0.0, 0, 0], [1, 0, 0], [1 + 1e-9, 0, 0]])
    with pytest.raises(et.InvalidTissueError, match="nearly coincident"):
        et.Tissue(pos, [[0, 1], [1, 2]])


def test_particles_without_links_and_disconnected_components():
    a = et.triangular_sheet(4, 4, k1=0.1, k2=0.1)
    pos = np.concatenate([a.positions, a.positions + [10.0, 0, 0], [[30.0, 0, 0], [31, 5, 0]]])
    links = np.concatenate([a.links, a.links + a.n_particles])
    t = et.Tissue(pos, links, k1=0.1, k2=0.1)
    t.rest_length = t.rest_length * 0.9  # prestress both components
    loads = et.Loads(t).anchor(np.arange(4), 10.0)  # the first component is anchored
    r = et.equilibrate(t, loads)
    assert r.converged, r.message
    assert independent_residual(r, loads) <= 1e-10


def test_chain_with_floppy_modes():
    """A straight chain with k1 = k2 = 0 has floppy rotations and bending
    mechanisms; stretching it still has a unique answer along the chain."""
    n = 12
    pos = np.stack([np.arange(n, dtype=float), np.zeros(n), np.zeros(n)], axis=1)
    links = np.stack([np.arange(n - 1), np.arange(1, n)], axis=1)
    t = et.Tissue(pos, links, k1=0.0, k2=0.0)
    loads = et.Loads(t).add_force([0], [-0.3, 0, 0]).add_force([n - 1], [0.3, 0, 0])
    r = et.equilibrate(t, loads)
    assert r.converged, r.message
    np.testing.assert_allclose(r.tissue.link_lengths(), 1.3, rtol=1e-9)


def test_rotations_beyond_pi():
    t = et.random_sheet(60, seed=3, k1=0.1, k2=0.1)
    from equitissue.mechanics.geometry import expmap

    spin = expmap(np.tile([0.0, 0.0, 2.5 * np.pi], (t.n_particles, 1)))
    rotated = et.Tissue(t.positions, t.links, orientations=spin, k1=0.1, k2=0.1)
    bent = rotated.copy()
    bent.orientations = expmap(np.random.default_rng(0).normal(scale=0.3, size=(t.n_particles, 3))) @ spin
    r = et.equilibrate(bent, et.scenes.clamp(bent))
    assert r.converged and independent_residual(r, et.scenes.clamp(bent)) <= 1e-10


@pytest.mark.parametrize("scale", [1e-3, 1e3])
def test_very_short_and_very_long_links(scale):
    t = et.random_sheet(60, seed=4, k1=0.05, k2=0.05)
    big = et.Tissue(t.positions * scale, t.links, k1=0.05, k2=0.05)
    loads = et.scenes.uniaxial(big, et.force_unit(big))
    r = et.equilibrate(big, loads)
    assert r.converged, r.message
    assert independent_residual(r, loads) <= 1e-10


def test_large_displacement_many_newton_steps():
    """10 F0 on a soft sheet: strains of order one; Newton with line search
    gets there without load stepping."""
    t = et.random_sheet(100, seed=5, k1=1e-4, k2=1e-4)
    loads = et.scenes.uniaxial(t, 10 * et.force_unit(t))
    r = et.equilibrate(t, loads, max_iter=200)
    assert r.converged, r.message
    strain = r.tissue.link_lengths() / r.tissue.rest_length - 1
    assert strain.max() > 0.3
