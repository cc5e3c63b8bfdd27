"""Save format round trip and VTK export read back with meshio."""

from __future__ import annotations

import numpy as np
import pytest

import equitissue as et
from equitissue import io, vtk


def test_npz_round_trip_is_exact(tmp_path):
    t = et.random_sheet(80, seed=2, k1=0.03, k2=0.02)
    loads = et.scenes.shear(t, et.force_unit(t))
    r = et.equilibrate(t, loads)
    path = io.save(tmp_path / "eq.npz", r.tissue, loads=loads, result=r, params={"k1": 0.03}, seed=2)
    back = io.load(path)
    for name in ("positions", "orientations", "links", "t0", "n0", "rest_length", "k1", "k2", "k3", "f_star"):
        np.testing.assert_array_equal(getattr(back["tissue"], name), getattr(r.tissue, name))
    for name in ("forces", "free_translation", "anchor_points"):
        np.testing.assert_array_equal(getattr(back["loads"], name), getattr(loads, name))
    assert back["meta"]["result"]["converged"] and back["meta"]["seed"] == 2
    assert back["meta"]["equitissue"] == et.__version__
    # the reloaded state is still the equilibrium
    F, M = et.forces(back["tissue"], back["loads"])
    assert np.abs(F).max() < 1e-9


def test_corrupt_and_missing_files(tmp_path):
    t = et.random_sheet(30, seed=1)
    path = io.save(tmp_path / "t.npz", t)
    data = path.read_bytes()
    (tmp_path / "cut.npz").write_bytes(data[: len(data) // 2])
    with pytest.raises(et.EquitissueError, match="corrupt or truncated"):
        io.load(tmp_path / "cut.npz")
    with pytest.raises(et.EquitissueError, match="no such file"):
        io.load(tmp_path / "absent.npz")
    np.savez(tmp_path / "other.npz", x=np.zeros(3))
    with pytest.raises(et.EquitissueError, match="not an equitissue file"):
        io.load(tmp_path / "other.npz")


def test_vtk_export_reads_back(tmp_path):
    meshio = pytest.importorskip("meshio")
    t = et.random_sheet(60, seed=3)
    loads = et.scenes.uniaxial(t, et.force_unit(t))
    r = et.equilibrate(t, loads)
    path = vtk.write_vtu(tmp_path / "sheet.vtu", r.tissue, loads)
    mesh = meshio.read(path)
    np.testing.assert_allclose(mesh.points, r.tissue.positions)
    np.testing.assert_array_equal(mesh.cells_dict["line"], r.tissue.links)
    tension = mesh.cell_data["tension"][0]
    np.testing.assert_allclose(tension, r.tissue.k3 * (r.tissue.link_lengths() - r.tissue.rest_length))
    assert tension.max() > 0  # stretched links under tension
    np.testing.assert_allclose(mesh.point_data["frame_z"], r.tissue.orientations[:, :, 2])
    np.testing.assert_allclose(mesh.cell_data["k3"][0], r.tissue.k3)
    pvd = vtk.write_series(tmp_path / "run.pvd", [(0.0, t, loads), (1.5, r.tissue, loads)])
    text = pvd.read_text()
    assert 'timestep="1.5"' in text and "run_00001.vtu" in text
    second = meshio.read(tmp_path / "run_00001.vtu")
    np.testing.assert_allclose(second.points, r.tissue.positions)
