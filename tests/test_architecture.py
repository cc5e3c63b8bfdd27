"""The shared pieces of the architecture: solver registry, adaptive stepping,
thread control, one serialisation path, one pair key, the link-law declaration."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest
from threadpoolctl import threadpool_info

import equitissue as et
from equitissue.mechanics import law
from equitissue.solvers import linsolve, stepping, threads
from equitissue.tissue import pair_keys


@pytest.fixture
def sheet():
    return et.random_sheet(80, seed=2, k1=0.02, k2=0.02)


# ------------------------------------------------------------ solver registry
class CountingLU(linsolve.SuperLU):
    """A user backend: SuperLU that counts its factorisations."""

    name = "counting-lu"

    def __init__(self) -> None:
        super().__init__()
        self.calls = 0

    def factor(self, K, shift=0.0, pattern=None):
        self.calls += 1
        super().factor(K, shift, pattern)


def test_registered_backend_is_used_by_equilibrate(sheet):
    linsolve.register("counting-lu", CountingLU, replace=True)
    loads = et.scenes.uniaxial(sheet, et.force_unit(sheet))
    ws = et.Workspace()
    r = et.equilibrate(sheet, loads, linear_solver="counting-lu", workspace=ws, stability=False)
    ref = et.equilibrate(sheet, loads, linear_solver="superlu")
    assert r.converged and r.linear_solver == "counting-lu" and ws.solver.calls == r.stats["factorizations"] > 0
    np.testing.assert_allclose(r.tissue.positions, ref.tissue.positions, atol=1e-9)
    assert "counting-lu" in linsolve.available_solvers()
    assert isinstance(ws.solver, linsolve.LinearSolver)


def test_registry_rejects_unknown_reserved_and_duplicate_names(sheet):
    with pytest.raises(ValueError, match="'auto', 'cholmod'"):
        et.equilibrate(sheet, None, linear_solver="no-such-solver")
    with pytest.raises(ValueError, match="reserved or already registered"):
        linsolve.register("auto", CountingLU)
    with pytest.raises(ValueError, match="reserved or already registered"):
        linsolve.register("superlu", CountingLU)


# ----------------------------------------------------------- adaptive stepping
class _Fake:
    def __init__(self, converged: bool, s: float) -> None:
        self.converged, self.iterations, self.tissue = converged, 1, s


def test_follow_halves_after_failure_and_doubles_after_success():
    asked = []

    def solve(state, s):  # fails whenever the step from the last state exceeds 0.3
        asked.append(s)
        return _Fake(s - state <= 0.3, s)

    path = stepping.follow(solve, 0.0, first=0.25, max_step=0.5)
    assert path.converged and path.reached == 1.0 and path.steps == len(asked)
    assert asked[:4] == [0.25, 0.75, 0.5, 1.0] and path.iterations == len(asked)


def test_follow_gives_up_below_min_step_and_reports_how_far_it_got():
    path = stepping.follow(lambda state, s: _Fake(s <= 0.5, s), 0.0, first=0.5, min_step=1 / 16)
    assert not path.converged and path.reached == 0.5 and path.state == 0.5
    assert path.result is not None and not path.result.converged


def test_follow_stops_when_no_equilibrium_exists():
    path = stepping.follow(lambda state, s: None, "start")
    assert path.result is None and path.reached == 0.0 and path.state == "start" and path.steps == 1


def test_follow_checks_its_steps():
    with pytest.raises(ValueError, match="min_step"):
        stepping.follow(lambda state, s: None, 0.0, first=0.0)


# -------------------------------------------------------------------- threads
def _blas_threads() -> set[int]:
    return {p["num_threads"] for p in threadpool_info() if p["user_api"] in ("blas", "openmp")}


def test_limited_sets_every_pool_and_restores_it():
    before = _blas_threads()
    with threads.limited(1):
        assert _blas_threads() == {1}
    assert _blas_threads() == before
    with threads.limited(None):
        assert _blas_threads() == before
    with pytest.raises(ValueError, match="threads"):
        with threads.limited(0):
            pass


def test_thread_policy_by_size():
    small, large = threads.SINGLE_THREAD_BELOW - 1, threads.SINGLE_THREAD_BELOW
    assert threads.for_unknowns(small) == 1 and threads.for_unknowns(large) is None
    assert threads.for_unknowns(small, 2) == 2 and threads.for_unknowns(small, None) is None
    for bad in (0, -1, 1.5, "two", True):
        with pytest.raises(ValueError, match="threads"):
            threads.for_unknowns(10, bad)


def _openmp_in_fresh_process(code: str, **env: str) -> subprocess.CompletedProcess:
    clean = {k: v for k, v in os.environ.items() if k != "OMP_THREAD_LIMIT"}
    return subprocess.run([sys.executable, "-W", "always", "-c", code], env={**clean, **env},
                          capture_output=True, text=True, check=True, timeout=120)


_REPORT = ("import os, equitissue\n"
           "from equitissue.solvers.threads import openmp_thread_limit\n"
           "print(openmp_thread_limit(), os.environ.get('OMP_THREAD_LIMIT'))")


def test_cholmod_loads_with_one_thread_openmp_teams_and_the_environment_is_restored():
    run = _openmp_in_fresh_process(_REPORT)
    assert run.stdout.split() == ["1", "None"], run.stdout
    assert "RuntimeWarning" not in run.stderr


def test_a_users_openmp_thread_limit_is_respected():
    run = _openmp_in_fresh_process(_REPORT, OMP_THREAD_LIMIT="2")
    assert run.stdout.split() == ["2", "2"], run.stdout


def test_libgomp_loaded_before_equitissue_is_reported():
    run = _openmp_in_fresh_process("import sksparse.cholmod\n" + _REPORT)
    assert run.stdout.split()[1] == "None" and int(run.stdout.split()[0]) > 1
    assert "RuntimeWarning" in run.stderr and "OMP_THREAD_LIMIT=1" in run.stderr


# -------------------------------------------------------------- serialisation
def test_tissue_and_loads_arrays_round_trip_bit_for_bit(sheet):
    loads = et.scenes.clamp(sheet)
    arrays = {**sheet.to_arrays(), **loads.to_arrays()}
    back = et.Tissue.from_arrays(arrays)
    for k in et.Tissue.FIELDS:
        assert np.array_equal(getattr(back, k), getattr(sheet, k)), k
    assert back.normal_rule == sheet.normal_rule and back.link_defaults == sheet.link_defaults
    lb = et.Loads.from_arrays(back, arrays)
    for k in et.Loads.FIELDS:
        assert np.array_equal(getattr(lb, k), getattr(loads, k), equal_nan=True), k
    assert lb.rest_scale is None and "loads/rest_scale" not in arrays  # optional fields: None is not stored
    loads.rest_scale = np.linspace(0.5, 1.5, sheet.n_links)
    assert np.array_equal(et.Loads.from_arrays(back, loads.to_arrays()).rest_scale, loads.rest_scale)


def test_from_arrays_names_the_missing_field_and_validates(sheet):
    arrays = sheet.to_arrays()
    del arrays["tissue/rest_length"]
    with pytest.raises(et.InvalidTissueError, match="rest_length"):
        et.Tissue.from_arrays(arrays)
    arrays = sheet.to_arrays()
    arrays["tissue/positions"] = arrays["tissue/positions"].copy()
    arrays["tissue/positions"][7, 1] = np.nan
    with pytest.raises(et.InvalidTissueError, match=r"positions.*7|7.*positions"):
        et.Tissue.from_arrays(arrays)


def test_pair_keys_are_order_free_and_invertible():
    pairs = np.array([[3, 1], [1, 3], [0, 9], [9, 0], [4, 5]])
    k = pair_keys(pairs, 10)
    assert k[0] == k[1] and k[2] == k[3] and len(set(k.tolist())) == 3
    i, j = np.divmod(k, 10)
    assert np.all(i < j) and np.array_equal(np.sort(pairs, axis=1), np.column_stack([i, j]))


# ------------------------------------------------------------------- link law
def test_link_law_declares_every_stiffness_once_and_tissue_fields_follow_it():
    assert sorted(t.parameter for t in law.TERMS) == sorted(law.STIFFNESSES)
    assert et.Tissue.LINK_PARAMETERS == (*law.STIFFNESSES, "f_star")
    assert set(law.STIFFNESSES) <= set(et.Tissue.MECHANICAL_LINK_FIELDS)


def test_link_terms_is_the_sum_of_the_declared_terms(sheet):
    from equitissue.mechanics import kernels
    from equitissue.mechanics.terms import link_terms

    t = sheet.copy()
    rng = np.random.default_rng(0)
    t.positions = t.positions + 0.05 * rng.standard_normal(t.positions.shape)
    d, tA, tB, nA, nB = t.link_vectors()
    total = (kernels.spatial.bend_e(d, tA, tB, t.k1) + kernels.spatial.twist_e(nA, nB, t.k2)
             + kernels.spatial.stretch_e(d, t.rest_length, t.k3))
    np.testing.assert_allclose(link_terms(t, planar=False, order=0).energy, total, rtol=1e-13)
    assert law.optional_terms_needed(t)
    t.k2 = np.zeros_like(t.k2)
    assert not law.optional_terms_needed(t)
