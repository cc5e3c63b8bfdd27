"""Export to VTK for ParaView, through meshio (optional dependency, extra ``io``).

Particles are points carrying their orientation frame (``frame_x``,
``frame_y``, ``frame_z``: the body axes in the lab frame, columns of the
orientation matrix), ``degree`` and ``cell_type``; if loads are given, ``external_force``,
``anchor_force`` (the springs of eq ``fix1``, ``-k0 (r - r0)``),
``anchor_stiffness`` and the constraint flags ``fixed_translation``,
``fixed_rotation`` (1 per locked lab axis, 0 free); with ``reference`` (the
initial state) ``displacement`` (``r - r_ref``, cell sizes); with
``reactions`` (``Equilibrium.reactions``) ``reaction`` (what the anchors and
constraints exert). Links are line cells carrying ``tension`` (axial force
``k3 (d - ell)``, eq ``Fpara``; positive = stretched), ``force`` (magnitude
of the link's whole force on its ends, eqs ``Fperp1``-``Fpara``),
``strain`` (``d/ell - 1``), ``rest_length``, ``f_star``, ``k1``, ``k2``,
``k3``. Forces in ``F0 = k3 d0``. A time series is a ParaView ``.pvd``
collection of ``.vtu`` files.
"""

from __future__ import annotations

from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

from ..errors import require_tissue
from ..mechanics.paper_form import link_forces

__all__ = ["tissue_mesh", "write_frames", "write_series", "write_vtu"]


def tissue_mesh(tissue, loads=None, *, reference=None, reactions=None):
    """A ``meshio.Mesh`` of the tissue (points = particles, lines = links).

    Point and cell data as in the module docstring: ``tension`` is the axial
    force of eq ``Fpara``, ``force`` the magnitude of the whole link force
    (eqs ``Fperp1``-``Fpara``), both in ``F0 = k3 d0``.

    Parameters
    ----------
    tissue : Tissue
        The state to export (positions in cell sizes).
    loads : Loads, optional
        Adds ``external_force``, ``anchor_force``, ``anchor_stiffness``,
        ``fixed_translation`` and ``fixed_rotation``.
    reference : Tissue, optional
        The initial state (same particles): adds ``displacement``.
    reactions : array_like (N, 3), optional
        Forces of the anchors and constraints (``Equilibrium.reactions``):
        adds ``reaction``.

    Returns
    -------
    meshio.Mesh

    Raises
    ------
    ImportError
        meshio is not installed (extra ``io``).
    ValueError
        ``reference`` or ``reactions`` do not have one row per particle.
    """
    require_tissue(tissue, "tissue_mesh")
    import meshio

    d = tissue.link_lengths()
    F_A, _, _ = link_forces(tissue)
    cell_data = {
        "tension": [tissue.k3 * (d - tissue.rest_length)],
        "force": [np.linalg.norm(F_A, axis=1)],
        "strain": [d / tissue.rest_length - 1.0],
        "rest_length": [tissue.rest_length], "f_star": [tissue.f_star],
        "k1": [tissue.k1], "k2": [tissue.k2], "k3": [tissue.k3],
    }
    point_data = _point_data(tissue, loads, reference, reactions)
    return meshio.Mesh(tissue.positions, [("line", tissue.links)], point_data=point_data, cell_data=cell_data)


def _point_data(tissue, loads, reference, reactions) -> dict[str, np.ndarray]:
    """The per-particle arrays of :func:`tissue_mesh`."""
    R, n = tissue.orientations, tissue.n_particles
    data = {"frame_x": R[:, :, 0], "frame_y": R[:, :, 1], "frame_z": R[:, :, 2],
            "degree": tissue.degree().astype(float), "cell_type": tissue.cell_type.astype(np.int32)}
    if loads is not None:
        data.update(external_force=loads.forces, anchor_force=loads.anchor_forces(tissue.positions),
                    anchor_stiffness=loads.anchor_stiffness.astype(float),
                    fixed_translation=(~loads.free_translation).astype(np.int8),
                    fixed_rotation=(~loads.free_rotation).astype(np.int8))
    if reference is not None and reference.n_particles != n:
        raise ValueError(f"reference: has {reference.n_particles} particles, the tissue {n}")
    for name, value in (("displacement", None if reference is None else tissue.positions - reference.positions),
                        ("reaction", reactions)):
        if value is None:
            continue
        value = np.asarray(value, dtype=float)
        if value.shape != (n, 3):
            raise ValueError(f"{name}: expected shape ({n}, 3), got {value.shape}")
        data[name] = value
    return data


def write_vtu(path, tissue, loads=None, *, reference=None, reactions=None) -> Path:
    """Write one ``.vtu`` file (open it in ParaView).

    Parameters
    ----------
    path : path
        Output file (parent directories are created).
    tissue : Tissue
        The state to export (:func:`tissue_mesh`).
    loads : Loads, optional
        Adds the external and anchor forces and the constraint flags.
    reference : Tissue, optional
        The initial state: adds ``displacement``.
    reactions : array_like (N, 3), optional
        ``Equilibrium.reactions``: adds ``reaction``.

    Returns
    -------
    pathlib.Path
        ``path``.

    Raises
    ------
    ImportError
        meshio is not installed (extra ``io``).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tissue_mesh(tissue, loads, reference=reference, reactions=reactions).write(path)
    return path


def write_series(path, frames) -> Path:
    """Write a time series as ``path`` (``.pvd``) plus one ``.vtu`` per frame.

    Parameters
    ----------
    path : path
        The ``.pvd`` collection; frame ``k`` is written next to it as
        ``<stem>_<k:05d>.vtu``.
    frames : iterable of (time, tissue) or (time, tissue, loads)
        Time in model units (seconds for plasticity runs).

    Returns
    -------
    pathlib.Path
        ``path``.

    Raises
    ------
    ImportError
        meshio is not installed (extra ``io``).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    entries = []
    for k, frame in enumerate(frames):
        time, tissue, *rest = frame
        vtu = path.with_name(f"{path.stem}_{k:05d}.vtu")
        write_vtu(vtu, tissue, rest[0] if rest else None)
        entries.append((time, vtu))
    return _collection(path, entries)


def _collection(path: Path, entries: list) -> Path:
    """Write the ``.pvd`` collection of ``(time, vtu path)`` entries."""
    lines = [f'    <DataSet timestep="{float(t)!r}" group="" part="0" file={quoteattr(v.name)}/>' for t, v in entries]
    path.write_text('<?xml version="1.0"?>\n<VTKFile type="Collection" version="0.1">\n  <Collection>\n'
                    + "\n".join(lines) + "\n  </Collection>\n</VTKFile>\n")
    return path


def write_frames(path, frames) -> Path:
    """Write recorded frames (no tissue needed) as ``path`` (``.pvd``) plus one ``.vtu`` each.

    For the samples of a plasticity run (:meth:`PlasticRun.write_vtk
    <equitissue.plasticity.PlasticRun.write_vtk>`): points are particles;
    lines are links where a frame has them (else every point is a vertex cell).

    Parameters
    ----------
    path : path
        The ``.pvd`` collection; frame ``k`` is ``<stem>_<k:05d>.vtu`` next to it.
    frames : iterable of (time, points, lines, point_data, cell_data)
        ``points`` (N, 3); ``lines`` (L, 2) int or None; ``point_data`` dict of
        (N, ...) arrays; ``cell_data`` dict of (L,) arrays (ignored without lines).

    Returns
    -------
    pathlib.Path
        ``path``.

    Raises
    ------
    ImportError
        meshio is not installed (extra ``io``).
    """
    import meshio

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    entries = []
    for k, (time, points, lines, point_data, cell_data) in enumerate(frames):
        vtu = path.with_name(f"{path.stem}_{k:05d}.vtu")
        if lines is None:
            cells, cell_data = [("vertex", np.arange(len(points))[:, None])], {}
        else:
            cells, cell_data = [("line", np.asarray(lines))], {n: [np.asarray(v)] for n, v in cell_data.items()}
        meshio.Mesh(np.asarray(points), cells, point_data=dict(point_data), cell_data=cell_data).write(vtu)
        entries.append((time, vtu))
    return _collection(path, entries)
