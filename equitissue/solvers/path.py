"""The result of a continuation: an equilibrium path (:class:`Path`).

A path is a sequence of converged equilibria ``(x_i, s_i)`` of
:func:`~.continuation.continuation`, with the stability of each (negative
eigenvalues of the stiffness matrix there) and the located critical points.
States are in the rigid-motion gauge of the start, as :func:`equitissue.equilibrate`
returns them (:func:`equitissue.remove_rigid_motion`; free bodies only), stored compactly
(positions and unit quaternions of the orientations, seven numbers per particle and point) and rebuilt as
:class:`~equitissue.Tissue` objects on access, so a path of thousands of
points does not hold thousands of tissues. Saved as ``.npz`` in the
library's format (``tissue/*`` for the reference tissue, ``path/*`` for the
path; :mod:`equitissue.io.npz`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path as FilePath

import numpy as np
from scipy.spatial.transform import Rotation

from ..errors import EquitissueError
from ..io.npz import FORMAT_VERSION, _to_json, read_arrays, write_atomic
from ..loads import Loads
from ..tissue import Tissue

__all__ = ["Path", "default_measure"]

_ARRAYS = ("parameter", "positions", "quaternions", "negative_modes", "measure", "limit_points", "bifurcations",
           "iterations", "factorizations", "seconds")


def default_measure(tissue: Tissue, first: Loads, last: Loads) -> Callable[[Tissue], float]:
    """The default path measure: mean displacement of the loaded particles along their load.

    A particle is loaded when the parameter changes its dead force (direction:
    the change of force from ``first`` to ``last``) or the target of a
    prescribed coordinate (direction: the change of target); the measure is
    the mean over those particles of ``(r_i - r_i^0) . e_i`` (cell sizes),
    ``r^0`` the positions of ``tissue``.

    Parameters
    ----------
    tissue : Tissue
        The reference state.
    first, last : Loads
        The loads at the path's start and stop.

    Returns
    -------
    callable
        ``measure(state) -> float``.
    """
    change = last.forces - first.forces
    if not np.any(change):
        change = np.nan_to_num(last.targets - first.targets)
    norm = np.linalg.norm(change, axis=1)
    loaded = norm > 1e-300
    e = change[loaded] / norm[loaded, None]
    r0 = tissue.positions[loaded].copy()

    def measure(state: Tissue) -> float:
        if not loaded.any():
            return 0.0
        return float(np.mean(np.einsum("ij,ij->i", state.positions[loaded] - r0, e)))

    return measure


class _States(Sequence):
    """Lazy sequence of the path's states (a :class:`Tissue` built per access)."""

    def __init__(self, path: Path) -> None:
        self._path = path

    def __len__(self) -> int:
        return len(self._path.parameter)

    def __getitem__(self, i):
        if isinstance(i, slice):
            return [self[j] for j in range(*i.indices(len(self)))]
        return self._path.state(i)


class Path:
    """An equilibrium path: parameter, measure and stability per point, critical points, lazy states.

    Attributes
    ----------
    parameter : ndarray (m,)
        The load parameter ``s`` of every point (units of ``loads_at``'s argument).
    measure : ndarray (m,)
        The user's scalar per point (default: :func:`default_measure`, cell sizes).
    negative_modes : ndarray (m,) of int
        Negative eigenvalues of the stiffness matrix at each point (rigid zero
        modes pinned); -1 where the backend could not count them.
    stable : ndarray (m,) of bool
        ``negative_modes == 0`` (a minimum of ``Pi``).
    limit_points, bifurcations : ndarray of int
        Indices of the located critical points (``s`` turns back / another
        branch crosses): the first converged point past the change of inertia,
        found by bisection.
    iterations, factorizations : ndarray (m,) of int
        Corrector iterations and factorisations spent on each point (those of
        the bisection included in the located points).
    seconds : ndarray (m,)
        Wall time spent on each point (failed attempts included; for a located
        point, its bisection; the first point's Newton solve not included).
    message : str
        Why the path ended (``"reached stop"``, ``"max_points=... reached"``, ...).
    reference : Tissue
        The tissue the path started from (states share its links and parameters).
    states : sequence of Tissue
        Lazy: ``path.states[i]`` builds the tissue of point ``i``.
    """

    def __init__(self, reference: Tissue, arrays: dict, message: str, meta: dict | None = None,
                 tracer=None) -> None:
        self.reference = reference
        self.parameter = np.asarray(arrays["parameter"], float)
        self._positions = np.asarray(arrays["positions"], float)
        self._quaternions = np.asarray(arrays["quaternions"], float)
        self.negative_modes = np.asarray(arrays["negative_modes"], np.int64)
        self.measure = np.asarray(arrays["measure"], float)
        self.limit_points = np.asarray(arrays["limit_points"], np.int64)
        self.bifurcations = np.asarray(arrays["bifurcations"], np.int64)
        self.iterations = np.asarray(arrays["iterations"], np.int64)
        self.factorizations = np.asarray(arrays["factorizations"], np.int64)
        self.seconds = np.asarray(arrays["seconds"], float)
        self.message = message
        self.meta = dict(meta or {})
        self._tracer = tracer
        self._measure = None

    @classmethod
    def from_points(cls, reference: Tissue, points: list, critical: list, message: str,
                    measure: Callable[[Tissue], float], tracer, sigma: float) -> Path:
        """Build a path from the tracer's converged points (:mod:`.continuation`).

        Parameters
        ----------
        reference : Tissue
            The start.
        points : list of PointData
            Converged points in path order.
        critical : list of (int, str)
            Indices and kinds (``"limit"``, ``"bifurcation"``) of located critical points.
        message : str
            Why the path ended.
        measure : callable
            ``measure(tissue) -> float``.
        tracer : Tracer
            Kept for :meth:`branch`.
        sigma : float
            The first arclength step (the step :meth:`branch` starts with).

        Returns
        -------
        Path
        """
        base = reference.copy()
        values, states = [], [tracer.system.gauged(reference, p.positions, p.orientations, p.s) for p in points]
        for P, R in states:
            base.positions, base.orientations = P, R
            values.append(float(measure(base)))
        arrays = {
            "parameter": [p.s for p in points],
            "positions": np.stack([P for P, _ in states]),
            "quaternions": np.stack([Rotation.from_matrix(R).as_quat() for _, R in states]),
            "negative_modes": [-1 if p.negative_modes is None else p.negative_modes for p in points],
            "measure": values,
            "limit_points": [i for i, k in critical if k == "limit"],
            "bifurcations": [i for i, k in critical if k == "bifurcation"],
            "iterations": [p.iterations for p in points],
            "factorizations": [p.factorizations for p in points],
            "seconds": [p.seconds for p in points],
        }
        meta = {"start": tracer.start, "stop": tracer.stop, "planar": tracer.system.planar, "weight": tracer.w,
                "sigma": sigma, "tol": tracer.options.tol}
        path = cls(reference, arrays, message, meta, tracer)
        path._measure = measure
        return path

    # ---------------------------------------------------------------- access
    @property
    def stable(self) -> np.ndarray:
        """``negative_modes == 0`` per point."""
        return self.negative_modes == 0

    @property
    def states(self) -> _States:
        """Lazy sequence of the states (each access builds a :class:`Tissue`)."""
        return _States(self)

    def __len__(self) -> int:
        return len(self.parameter)

    def state(self, i: int) -> Tissue:
        """The tissue at point ``i`` (a new object; the reference's links and parameters).

        Parameters
        ----------
        i : int
            Point index (negative counts from the end).

        Returns
        -------
        Tissue
        """
        R = Rotation.from_quat(self._quaternions[i]).as_matrix()
        return self.reference.with_state(self._positions[i], R)

    def __repr__(self) -> str:
        return (f"Path({len(self)} points, s from {self.parameter[0]:.4g} to {self.parameter[-1]:.4g}, "
                f"limit_points={self.limit_points.tolist()}, bifurcations={self.bifurcations.tolist()}, "
                f"{self.message!r})")

    # ------------------------------------------------------------- branching
    def branch(self, i: int, *, directions: tuple[int, ...] = (1, -1), loads_at=None,
               max_points: int | None = None, step: float | None = None, progress: bool | None = None,
               measure: Callable | None = None, stable_only: bool | None = None) -> list[Path]:
        """Switch onto the branch bifurcating at point ``i``, along its null mode, in both directions.

        The null mode is the eigenvector of the stiffness matrix's eigenvalue
        nearest zero at point ``i`` (inverse iteration on its factorisation),
        made orthogonal to the path's tangent; the first branch point is the
        corrector's solution on the hyperplane at arclength ``step`` along it,
        and the branch is then followed as the path was (same stop, options).

        Parameters
        ----------
        i : int
            Index of a bifurcation (normally one of :attr:`bifurcations`).
        directions : tuple of {1, -1}, default (1, -1)
            Which sides of the null mode to follow.
        loads_at : callable, optional
            Needed for a path read by :meth:`load` (a function is not saved).
        max_points : int, optional
            Most points per branch; default the path's.
        step : float, optional
            First arclength step along the null mode (path metric); default the path's first step.
        progress : bool, optional
            As in :func:`~.continuation.continuation`.
        measure : callable, optional
            Default: the path's own measure when it was computed here, else the default measure.
        stable_only : bool, optional
            Stop each branch at its first unstable point; default the path's own setting.

        Returns
        -------
        list of Path
            One per direction, each starting at point ``i``.

        Raises
        ------
        ValueError
            ``i`` out of range, a bad direction, or no ``loads_at`` for a loaded path.
        ConvergenceError
            The corrector found no point on the branch.
        """
        from .continuation import branch_paths

        if not -len(self) <= i < len(self):
            raise ValueError(f"point {i} does not exist (the path has {len(self)} points)")
        if any(d not in (1, -1) for d in directions):
            raise ValueError(f"directions must be 1 or -1, not {directions!r}")
        return branch_paths(self, i % len(self), directions, loads_at, max_points, step, progress, measure,
                            stable_only)

    # ------------------------------------------------------------------ files
    def save(self, path) -> FilePath:
        """Write the path to ``path`` (``.npz``; atomically; the reference tissue as ``tissue/*``).

        Parameters
        ----------
        path : path
            Output file (parent directories are created).

        Returns
        -------
        pathlib.Path
        """
        from .. import __version__

        path = FilePath(path)
        arrays = self.reference.to_arrays("tissue/")
        arrays.update({f"path/{k}": np.asarray(getattr(self, "_" + k if k in ("positions", "quaternions") else k))
                       for k in _ARRAYS})
        meta = {"format": FORMAT_VERSION, "equitissue": __version__, "kind": "path", "message": self.message,
                "normal_rule": self.reference.normal_rule, "link_defaults": self.reference.link_defaults,
                "path": self.meta}
        arrays["meta"] = np.array(_to_json(meta))
        path.parent.mkdir(parents=True, exist_ok=True)
        write_atomic(path, lambda fh: np.savez(fh, **arrays))
        return path

    @classmethod
    def load(cls, path) -> Path:
        """Read a path written by :meth:`save`.

        Parameters
        ----------
        path : path
            The ``.npz`` file.

        Returns
        -------
        Path
            Without the loads function: :meth:`branch` then needs ``loads_at``.

        Raises
        ------
        EquitissueError
            Missing, corrupt, or not a path file.
        """
        path = FilePath(path)
        arrays, meta = read_arrays(path, ("path/parameter",), "equitissue path file")
        if meta.get("format") != FORMAT_VERSION or meta.get("kind") != "path":
            raise EquitissueError(f"{path}: not a path file of format {FORMAT_VERSION}")
        reference = Tissue.from_arrays(arrays, "tissue/")
        values = {k: arrays[f"path/{k}"] for k in _ARRAYS if f"path/{k}" in arrays}
        values.setdefault("seconds", np.zeros(len(values["parameter"])))  # files written before it was kept
        return cls(reference, values, meta["message"], meta["path"])
