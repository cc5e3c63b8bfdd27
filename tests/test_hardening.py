"""Failure paths and bad input found by a new user's trial (API side; the CLI side is in test_cli.py)."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

import equitissue as et
from equitissue import io
from equitissue.errors import InvalidLoadsError, InvalidTissueError
from equitissue.io.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from equitissue.plasticity import Plasticity, PlasticityError, PlasticityParams
from equitissue.plasticity.state import Targets


def creep_setup(n: int = 40, load: float = 2.5):
    """The command line's creep scene: it tears after about 60 events at these sizes."""
    sheet = et.random_sheet(n, seed=0)
    loads = et.scenes.uniaxial(sheet, load * et.force_unit(sheet))
    edges = np.flatnonzero(np.any(loads.forces != 0, axis=1))
    loads.lock_rotation(edges)
    return sheet, loads, edges


# ------------------------------------------------------------ runs that never end
def test_zero_total_rate_ends_the_run():
    params = PlasticityParams(removal_rate=0, insertion_rate=0, relaxation_rate=0)
    run = Plasticity(params).run(et.random_sheet(60, seed=1), None, events=5, progress=False)
    assert run.reason == "no_events" and run.n_events == 0 and run.n_steps == 0


def test_zero_total_rate_with_until_reaches_until():
    params = PlasticityParams(removal_rate=0, insertion_rate=0)
    run = Plasticity(params).run(et.random_sheet(30, seed=1), None, events=5, until=3.0, progress=False)
    assert run.reason == "until" and run.time == 3.0 and run.n_events == 0


def test_single_particle_run_ends_without_warnings():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        run = Plasticity(PlasticityParams(alpha=1.0)).run(et.random_sheet(1), None, events=3, progress=False)
    assert run.reason == "no_events"


@pytest.mark.parametrize("kwargs, field", [
    (dict(alpha=1, polarity=(0, 0, 0)), "polarity"),
    (dict(polarity=(np.nan, 0, 0)), "polarity"),
    (dict(polarity=(1, 0)), "polarity"),
    (dict(removal_rate=np.nan), "removal_rate"),
    (dict(insertion_rate=np.inf), "insertion_rate"),
    (dict(d_max=0), "d_max"),
    (dict(sigma=-1.0), "sigma"),
    (dict(max_iter=0), "max_iter"),
])
def test_bad_plasticity_parameters_name_the_field(kwargs, field):
    with pytest.raises(ValueError, match=field) as info:
        PlasticityParams(**kwargs)
    assert "np.float64" not in str(info.value)


# ------------------------------------------------------------ failures save what was computed
def test_failed_run_saves_out_and_checkpoint(tmp_path):
    sheet, loads, edges = creep_setup()
    with pytest.raises(PlasticityError, match="no equilibrium") as info:
        Plasticity().run(sheet, loads, events=2000, hardened=edges, checkpoint=tmp_path / "ck.npz", out=tmp_path,
                         progress=False)
    err = info.value
    assert err.result.reason == "failed" and err.result.n_events > 0
    saved = json.loads((tmp_path / "run.json").read_text())
    assert saved["reason"] == "failed" and saved["n_events"] == err.result.n_events
    events = np.load(tmp_path / "events.npz")
    assert len(events["kind"]) == err.result.n_steps
    final = io.load(tmp_path / "tissue.npz")  # the one save format, versioned
    assert final["meta"]["equitissue"] == et.__version__ and final["meta"]["format"] == io.FORMAT_VERSION
    assert final["tissue"].n_links == err.result.tissue.n_links
    assert not list(tmp_path.glob("*.tmp"))  # every file written atomically, nothing left behind


def test_out_is_stored_absolute(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert Targets(3, None, out="rel").out == str(tmp_path / "rel")


# ------------------------------------------------------------ checkpoints validated on resume
@pytest.fixture
def checkpoint(tmp_path):
    path = tmp_path / "ck.npz"
    Plasticity().run(et.random_sheet(30, seed=2), None, events=2, checkpoint=path, progress=False)
    return path


def edited(path, arrays=None, meta=None, drop_array=None, drop_meta=None):
    a, m = load_checkpoint(path)
    a.update(arrays or {})
    m.update(meta or {})
    a.pop(drop_array, None)
    m.pop(drop_meta, None)
    path.unlink()
    save_checkpoint(path, a, m)  # a valid digest over the edited contents
    return path


def test_checkpoint_records_the_library_version(checkpoint):
    assert load_checkpoint(checkpoint)[1]["equitissue"] == et.__version__


def test_checkpoint_of_another_version_warns(checkpoint):
    edited(checkpoint, meta={"equitissue": "0.0.1"})
    with pytest.warns(UserWarning, match="written by equitissue 0.0.1"):
        Plasticity.resume(checkpoint, progress=False)


def test_checkpoint_with_nan_positions_is_refused(checkpoint):
    pos = load_checkpoint(checkpoint)[0]["tissue/positions"].copy()
    pos[4, 1] = np.nan
    edited(checkpoint, arrays={"tissue/positions": pos})
    with pytest.raises(CheckpointError, match=r"positions\[4\]"):
        Plasticity.resume(checkpoint, progress=False)


def test_checkpoint_with_out_of_range_links_is_refused(checkpoint):
    links = load_checkpoint(checkpoint)[0]["tissue/links"].copy()
    links[2, 1] = 10_000
    edited(checkpoint, arrays={"tissue/links": links})
    with pytest.raises(CheckpointError, match=r"links\[2\].*out of range"):
        Plasticity.resume(checkpoint, progress=False)


@pytest.mark.parametrize("array, key", [("reactions", None), (None, "targets"), (None, "rng")])
def test_checkpoint_missing_a_field_is_refused(checkpoint, array, key):
    edited(checkpoint, drop_array=array, drop_meta=key)
    with pytest.raises(CheckpointError, match=f"missing field '{array or key}'"):
        Plasticity.resume(checkpoint, progress=False)


def test_checkpoint_with_misfit_arrays_is_refused(checkpoint):
    edited(checkpoint, arrays={"reactions": np.zeros((3, 3))})
    with pytest.raises(CheckpointError, match="reactions"):
        Plasticity.resume(checkpoint, progress=False)


# ------------------------------------------------------------ io.save
def test_save_refuses_loads_of_another_tissue(tmp_path):
    a, b = et.random_sheet(50, seed=0), et.random_sheet(60, seed=1)
    with pytest.raises(InvalidLoadsError):
        io.save(tmp_path / "x.npz", a, loads=et.scenes.uniaxial(b, 1.0))
    assert not (tmp_path / "x.npz").exists()


def test_save_accepts_numpy_scalars_in_params(tmp_path):
    t = et.random_sheet(30, seed=0)
    io.save(tmp_path / "x.npz", t, params={"k1": np.float64(0.01), "n": np.int64(30), "v": np.arange(2)},
            seed=np.int64(3))
    meta = io.load(tmp_path / "x.npz")["meta"]
    assert meta["params"] == {"k1": 0.01, "n": 30, "v": [0, 1]} and meta["seed"] == 3


def test_pickled_file_message_gives_no_pickle_advice(tmp_path):
    path = tmp_path / "obj.npz"
    np.savez(path, meta=np.array([{"a": 1}], dtype=object), **{f"tissue/{k}": np.zeros(1) for k in et.Tissue.FIELDS})
    with pytest.raises(et.EquitissueError, match="pickled Python objects") as info:
        io.load(path)
    assert "allow_pickle" not in str(info.value)


# ------------------------------------------------------------ messages
def test_k3_zero_names_k3_not_f_star():
    with pytest.raises(InvalidTissueError, match=r"k3\[0\]: is 0.*give k3 > 0 or f_star"):
        et.random_sheet(50, seed=0, k3=0)
    assert et.random_sheet(50, seed=0, k3=0, f_star=0.3).n_links > 0  # explicit f_star: allowed


@pytest.mark.parametrize("seed", [-1, 1.5, "x"])
def test_bad_seed_is_named(seed):
    with pytest.raises(ValueError, match="seed must be an integer >= 0"):
        et.random_sheet(20, seed=seed)


def test_string_positions_are_named():
    with pytest.raises(InvalidTissueError, match="positions: must be numbers"):
        et.Tissue([["a", "b", "c"]], [])
    with pytest.raises(InvalidTissueError, match="k3: must be numbers"):
        et.Tissue([[0, 0, 0], [1, 0, 0]], [[0, 1]], k3="stiff")


def test_messages_show_plain_numbers():
    with pytest.raises(InvalidTissueError) as info:
        et.Tissue([[0, 0, 0], [1, 0, 0]], [[0, 1]], k3=np.float64(-1))
    assert str(info.value) == "k3[0]: must be non-negative, got -1.0"


def test_force_unit_of_a_tissue_without_links():
    with pytest.raises(InvalidTissueError, match="no links"):
        et.force_unit(et.random_sheet(1))


# ------------------------------------------------------------ outputs
def test_vtk_carries_displacement_reactions_flags_and_link_fields(tmp_path):
    meshio = pytest.importorskip("meshio")
    from equitissue import vtk

    sheet = et.random_sheet(60, seed=0)
    loads = et.scenes.plate_bending(sheet, 0.05 * et.force_unit(sheet))
    r = et.equilibrate(sheet, loads)
    path = vtk.write_vtu(tmp_path / "b.vtu", r.tissue, loads, reference=sheet, reactions=r.reactions)
    mesh = meshio.read(path)
    pd, cd = mesh.point_data, {k: v[0] for k, v in mesh.cell_data.items()}
    np.testing.assert_allclose(pd["displacement"], r.tissue.positions - sheet.positions)
    np.testing.assert_allclose(pd["reaction"], r.reactions)
    assert (pd["fixed_translation"].sum(axis=1) == 3).sum() == (~loads.free_translation.all(axis=1)).sum()
    assert pd["fixed_rotation"].any() and "anchor_force" in pd and "anchor_stiffness" in pd
    np.testing.assert_array_equal(cd["rest_length"], r.tissue.rest_length)
    np.testing.assert_array_equal(cd["f_star"], r.tissue.f_star)
    with pytest.raises(ValueError, match="reference: has 30 particles"):
        vtk.write_vtu(tmp_path / "c.vtu", r.tissue, loads, reference=et.random_sheet(30, seed=0))


def test_run_figure_has_title_colour_bar_and_side_view_when_3d():
    matplotlib = pytest.importorskip("matplotlib")
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from equitissue.io.plot import plot_run

    sheet = et.random_sheet(60, seed=0)
    loads = et.scenes.plate_bending(sheet, 0.05 * et.force_unit(sheet))
    bent = et.equilibrate(sheet, loads).tissue
    fig = plot_run(bent, loads, reference=sheet, title="bending")
    titles = [ax.get_title() for ax in fig.axes]
    assert fig._suptitle.get_text() == "bending" and "side view (x, z)" in titles and "top view (x, y)" in titles
    assert sum("strain" in ax.get_ylabel() for ax in fig.axes) == 2  # a colour bar per view
    plt.close(fig)
    flat = plot_run(sheet, None)
    assert [ax.get_title() for ax in flat.axes].count("side view (x, z)") == 0 and len(flat.axes) == 2
    plt.close(flat)


@pytest.mark.parametrize("kwargs, text", [
    (dict(events=5, seed=-1), "seed must be an integer >= 0"),
    (dict(events=-1), "events must be an integer >= 0"),
    (dict(until=float("nan")), "until must be a finite time"),
    (dict(events=5, checkpoint_every=0), "checkpoint_every must be a positive integer"),
])
def test_bad_run_arguments_are_named(kwargs, text):
    with pytest.raises(ValueError, match=text):
        Plasticity().run(et.random_sheet(20, seed=0), None, progress=False, **kwargs)


def test_checkpoint_with_a_malformed_time_is_refused(checkpoint):
    edited(checkpoint, meta={"time": "soon"})
    with pytest.raises(CheckpointError, match="malformed field"):
        Plasticity.resume(checkpoint, progress=False)


def test_input_errors_survive_pickling():
    """Errors raised in a worker process reach the parent intact (a process pool pickles them)."""
    import pickle

    from equitissue.errors import InvalidLoadsError, InvalidTissueError

    for cls in (InvalidLoadsError, InvalidTissueError):
        err = pickle.loads(pickle.dumps(cls("forces", "must be finite", 7)))
        assert type(err) is cls and str(err) == "forces[7]: must be finite" and err.index == 7
