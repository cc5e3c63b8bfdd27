"""Bad solver arguments are clear ValueErrors naming the argument; failure paths tell the truth."""

from __future__ import annotations

import numpy as np
import pytest

import equitissue as et


@pytest.fixture(scope="module")
def sheet():
    return et.random_sheet(60, seed=1, k1=0.05, k2=0.05)


@pytest.mark.parametrize("kwargs, name", [
    ({"tol": float("inf")}, "tol"), ({"tol": 0.0}, "tol"), ({"tol": -1e-9}, "tol"), ({"tol": float("nan")}, "tol"),
    ({"max_iter": 0}, "max_iter"), ({"max_iter": -3}, "max_iter"), ({"max_iter": 2.5}, "max_iter"),
    ({"max_time": 0.0}, "max_time"), ({"max_time": -1.0}, "max_time"),
    ({"max_rotation": -0.1}, "max_rotation"), ({"max_link_change": 0.0}, "max_link_change"),
    ({"continuation": "sometimes"}, "continuation"), ({"continuation": 1}, "continuation"),
    ({"method": "rk4", "dt": -0.1}, "dt"), ({"method": "rk4", "max_iter": 10}, "max_iter"),
    ({"method": "rk4", "linear_solver": "superlu"}, "linear_solver"), ({"method": "lbfgs"}, "method"),
])
def test_bad_arguments_are_named(sheet, kwargs, name):
    before = sheet.positions.copy()
    with pytest.raises(ValueError, match=name):
        et.equilibrate(sheet, et.scenes.uniaxial(sheet, et.force_unit(sheet)), **kwargs)
    assert np.array_equal(sheet.positions, before)


def test_pure_torque_on_a_free_planar_body_has_no_equilibrium():
    t = et.random_sheet(200, seed=3)
    torques = np.zeros((t.n_particles, 3))
    torques[5, 2] = 0.1
    with pytest.raises(et.NoEquilibriumError, match="net external"):
        et.equilibrate(t, et.Loads(t, torques=torques))
    with pytest.raises(et.NoEquilibriumError):
        et.equilibrate(t, et.Loads(t, torques=torques), planar=False)


def test_balanced_torques_on_a_free_planar_body_are_fine():
    t = et.random_sheet(100, seed=2, k1=0.05, k2=0.05)
    torques = np.zeros((t.n_particles, 3))
    torques[3, 2], torques[40, 2] = 0.01, -0.01
    r = et.equilibrate(t, et.Loads(t, torques=torques))
    assert r.converged and r.planar


def test_load_stepping_counts_all_the_work(sheet):
    loads = et.scenes.shear(sheet, 4 * et.force_unit(sheet))
    r = et.equilibrate(sheet, loads, continuation=True)
    assert r.converged and r.stats["load_steps"] > 1
    assert r.iterations == r.stats["load_step_iterations"] > r.history.size - 1
    assert r.wall_time > 0


def test_far_from_the_origin_the_failure_says_why(sheet):
    far = et.Tissue(sheet.positions + 1e6, sheet.links, k1=0.05, k2=0.05)
    r = et.equilibrate(far, et.scenes.uniaxial(far, et.force_unit(far)), tol=1e-12, max_iter=30)
    assert not r.converged and "tolerances are absolute" in r.message and "origin" in r.message


@pytest.mark.parametrize("kwargs, name", [
    ({"tolerance": 1e-6}, "'tolerance' for method='newton'"),
    ({"method": "rk4", "max_rotation": 1.0}, "'max_rotation' for method='rk4'"),
    ({"method": "rk4", "workspace": None}, "'workspace' for method='rk4'"),
])
def test_unknown_options_are_named_with_the_methods_own(sheet, kwargs, name):
    with pytest.raises(TypeError, match=name) as error:
        et.equilibrate(sheet, **kwargs)
    assert "its options:" in str(error.value)


NOT_A_TISSUE = np.zeros((4, 3))


@pytest.mark.parametrize("call, where", [
    (lambda: et.equilibrate(NOT_A_TISSUE), "equilibrate"),
    (lambda: et.forces(NOT_A_TISSUE), "forces"),
    (lambda: et.energy(None), "energy"),
    (lambda: et.link_forces([1, 2]), "link_forces"),
    (lambda: et.link_energies("sheet"), "link_energies"),
    (lambda: et.force_unit(NOT_A_TISSUE), "force_unit"),
    (lambda: et.Loads(NOT_A_TISSUE), "Loads"),
    (lambda: et.scenes.uniaxial(NOT_A_TISSUE, 1.0), "scenes"),
    (lambda: et.scenes.stretch(NOT_A_TISSUE, 0.1), "scenes"),
    (lambda: et.remove_rigid_motion(et.random_sheet(10), NOT_A_TISSUE), "remove_rigid_motion"),
    (lambda: et.continuation(NOT_A_TISSUE, lambda s: None, 0.0, 1.0), "continuation"),
    (lambda: et.check_stability(NOT_A_TISSUE), "check_stability"),
    (lambda: et.stiffness_matrix(NOT_A_TISSUE), "stiffness_matrix"),
    (lambda: et.analysis.uniaxial_moduli(NOT_A_TISSUE), "uniaxial_moduli"),
    (lambda: et.analysis.shear_modulus(NOT_A_TISSUE), "shear_modulus"),
    (lambda: et.analysis.bending_modulus(NOT_A_TISSUE), "bending_modulus"),
    (lambda: et.analysis.tangent_uniaxial_moduli(NOT_A_TISSUE), "tangent_uniaxial_moduli"),
    (lambda: et.analysis.tangent_shear_modulus(NOT_A_TISSUE), "tangent_shear_modulus"),
    (lambda: et.analysis.linear_response(NOT_A_TISSUE, None), "linear_response"),
    (lambda: et.analysis.equilibrium_sensitivity(NOT_A_TISSUE), "equilibrium_sensitivity"),
    (lambda: et.io.save("never-written.npz", NOT_A_TISSUE), "save"),
    (lambda: et.io.vtk.tissue_mesh(NOT_A_TISSUE), "tissue_mesh"),
])
def test_anything_but_a_tissue_is_a_type_error_that_names_the_call(call, where):
    with pytest.raises(TypeError, match=f"^{where}: tissue must be a Tissue, not "):
        call()


def test_rigid_motion_of_another_particle_set_is_refused():
    start, other = et.random_sheet(20, seed=0), et.random_sheet(30, seed=0)
    with pytest.raises(ValueError, match="state has 30 particles, start has 20"):
        et.remove_rigid_motion(start, other)
    with pytest.raises(ValueError, match="loads are built for 30 particles, start has 20"):
        et.remove_rigid_motion(start, start, et.Loads(other))


def test_zero_rest_lengths_are_blamed_not_the_default_bell_force():
    with pytest.raises(et.InvalidTissueError, match="^rest_length: is 0 on every link"):
        et.Tissue(np.array([[0.0, 0, 0], [1, 0, 0]]), [[0, 1]], rest_length=0.0)


@pytest.mark.parametrize("scene, strain", [("stretch", float("nan")), ("stretch", float("inf")), ("stretch", -1.0),
                                           ("shear_displacement", float("inf")), ("shear_displacement", float("nan"))])
def test_displacement_scenes_name_a_bad_strain(sheet, scene, strain):
    with pytest.raises(ValueError, match="^strain must be a finite number"):
        getattr(et.scenes, scene)(sheet, strain)


def test_plasticity_names_a_wrong_params_or_tissue_type():
    from equitissue.plasticity import Plasticity

    with pytest.raises(TypeError, match="^Plasticity: params must be a PlasticityParams"):
        Plasticity({"d_max": 2.0})
    with pytest.raises(TypeError, match="^Plasticity.run: tissue must be a Tissue, not ndarray"):
        Plasticity().run(NOT_A_TISSUE, events=1)


def test_a_sweep_refuses_a_task_or_point_of_the_wrong_kind_before_running(tmp_path):
    out = tmp_path / "sweep.jsonl"
    with pytest.raises(TypeError, match="^run_sweep: task must be a callable"):
        et.sweep.run_sweep(5, [{}], out)
    with pytest.raises(TypeError, match=r"^run_sweep: params\[1\] must be a dict"):
        et.sweep.run_sweep(dict, [{}, [1, 2]], out)
    assert not out.exists()
