"""Saving and loading tissues, loads and equilibria (NumPy ``.npz``).

Format (``FORMAT_VERSION = 1``): one uncompressed ``.npz`` archive holding

* ``tissue/<field>`` for every field of ``Tissue.FIELDS`` (``positions``,
  ``orientations``, ``links``, ``t0``, ``n0``, ``rest_length``, ``k1``, ``k2``,
  ``k3``, ``f_star``), float64/int64 exactly as in memory, and ``tissue/meta``
  (``normal_rule``, ``link_defaults``): :meth:`Tissue.to_arrays`, the one
  serialisation that checkpoints and plastic runs use too;
* ``loads/<field>`` for ``Loads.FIELDS`` (``forces``, ``torques``,
  ``anchor_stiffness``, ``anchor_points``, ``free_translation``,
  ``free_rotation``) if loads were given (:meth:`Loads.to_arrays`);
* ``meta``: a JSON string with ``format``, ``equitissue`` (library version),
  ``normal_rule``, ``link_defaults``, and the caller's ``params``, ``seed`` and
  an equilibrium summary (converged, reason, residual, iterations) if given.

Why npz: it needs nothing beyond numpy, stores the arrays bit for bit (so a
loaded tissue is exactly the saved one), and is read by any numpy. Writes
are atomic (temporary file, then rename).
"""

from __future__ import annotations

import json
import os
import tempfile
import zipfile
from pathlib import Path

import numpy as np

from ..errors import EquitissueError, require_tissue
from ..loads import Loads
from ..tissue import Tissue

__all__ = ["FORMAT_VERSION", "load", "save"]

FORMAT_VERSION = 1


def save(path, tissue: Tissue, *, loads: Loads | None = None, result=None, params: dict | None = None,
         seed: int | None = None) -> Path:
    """Write ``tissue`` (and optionally ``loads``, a result summary, run parameters and the seed).

    The file ``path`` (``.npz``, format of the module docstring) is written
    atomically: a temporary file in the same directory, then a rename.

    Parameters
    ----------
    path : path
        Output file (parent directories are created).
    tissue : Tissue
        Stored bit for bit (model units: cell sizes, ``F0 = k3 d0``).
    loads : Loads, optional
        Stored as ``loads/<field>`` if given.
    result : Equilibrium, optional
        Its summary (converged, reason, residual, iterations, method) goes
        into ``meta``.
    params : dict, optional
        JSON-serialisable run parameters stored in ``meta`` (numpy scalars
        and arrays are converted to numbers and lists).
    seed : int, optional
        Random seed stored in ``meta``.

    Returns
    -------
    pathlib.Path
        ``path``.

    Raises
    ------
    TypeError
        ``params`` is not JSON serialisable.
    InvalidTissueError, InvalidLoadsError
        ``tissue`` is malformed, or ``loads`` were built for another tissue
        (nothing is written).
    OSError
        The file cannot be written (nothing is left behind); ``IsADirectoryError``
        if ``path`` is a directory.
    """
    from .. import __version__

    require_tissue(tissue, "save")
    path = Path(path)
    if path.is_dir():
        raise IsADirectoryError(f"{str(path)!r} is a directory; save writes a file, e.g. {str(path / 'tissue.npz')!r}")
    tissue.validate()
    arrays = tissue.to_arrays("tissue/")
    if loads is not None:
        loads.check(tissue)  # loads of another tissue would make a file that cannot be loaded
        arrays.update(loads.to_arrays("loads/"))
    meta = {"format": FORMAT_VERSION, "equitissue": __version__, "normal_rule": tissue.normal_rule,
            "link_defaults": tissue.link_defaults, "params": params or {}, "seed": seed}
    if result is not None:
        meta["result"] = {"converged": bool(result.converged), "reason": result.reason.name,
                          "residual": float(result.residual), "iterations": int(result.iterations),
                          "method": result.method}
    arrays["meta"] = np.array(_to_json(meta))
    path.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(path, lambda fh: np.savez(fh, **arrays))
    return path


def write_atomic(path: Path, write) -> None:
    """Write ``path`` through ``write(fh)`` into a temporary file in the same folder, then rename it.

    Parameters
    ----------
    path : pathlib.Path
        The file (its folder must exist).
    write : callable
        ``write(fh)`` writes the contents to the binary file ``fh``.

    Raises
    ------
    OSError
        The file cannot be written (nothing is left behind).
    """
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def read_arrays(path, required: tuple[str, ...], kind: str = "equitissue file") -> tuple[dict, dict]:
    """Every array of the ``.npz`` file ``path`` and its JSON ``meta``.

    Parameters
    ----------
    path : path
        The file.
    required : tuple of str
        Fields (besides ``meta``) the file must hold.
    kind : str, default "equitissue file"
        What the file should be, for the error message.

    Returns
    -------
    arrays : dict
        Name -> array, ``meta`` included.
    meta : dict
        The decoded metadata.

    Raises
    ------
    EquitissueError
        Missing, truncated or corrupt file, or a required field missing.
    """
    path = Path(path)
    if path.is_dir():
        raise EquitissueError(f"{path}: is a directory, not a saved tissue (.npz file)")
    if not path.exists():
        raise EquitissueError(f"{path}: no such file")
    try:
        with np.load(path, allow_pickle=False) as data:
            files = set(data.files)
            if "meta" not in files or not all(k in files for k in required):
                raise EquitissueError(f"{path}: not an {kind} (missing fields)")
            meta = json.loads(str(data["meta"]))
            arrays = {k: data[k] for k in files}
    except (zipfile.BadZipFile, OSError, ValueError, EOFError, KeyError) as exc:
        raise _corrupt(path, exc) from None
    return arrays, meta


def _plain(value):
    """``json.dumps`` default: numpy scalars and arrays as Python numbers and lists."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"params: {type(value).__name__} is not JSON serialisable (use numbers, strings, lists, dicts)")


def _to_json(meta: dict) -> str:
    """``meta`` as JSON, numpy scalars and arrays converted; TypeError naming the bad value."""
    return json.dumps(meta, default=_plain)


def _corrupt(path: Path, exc: Exception) -> EquitissueError:
    """The error for an unreadable file (numpy's advice on pickles replaced: equitissue files hold none)."""
    why = str(exc)
    if "pickle" in why:
        why = "it holds pickled Python objects, which equitissue files never contain; not loaded, for safety"
    return EquitissueError(f"{path}: corrupt or truncated file, or not an equitissue file ({why})")


def load(path) -> dict:
    """Read a file written by :func:`save`.

    Parameters
    ----------
    path : path
        The ``.npz`` file.

    Returns
    -------
    dict
        ``tissue`` (a :class:`Tissue`, exactly as saved), ``loads`` (a
        :class:`Loads` or None) and ``meta`` (the JSON metadata).

    Raises
    ------
    EquitissueError
        If the file is missing, truncated, corrupt or not an equitissue file.
    """
    path = Path(path)
    arrays, meta = read_arrays(path, tuple(f"tissue/{k}" for k in Tissue.REQUIRED_FIELDS))
    if meta.get("format") != FORMAT_VERSION:
        from .. import __version__

        raise EquitissueError(f"{path}: format {meta.get('format')!r} (written by equitissue "
                              f"{meta.get('equitissue', 'unknown')}); this library ({__version__}) reads format "
                              f"{FORMAT_VERSION}")
    if "tissue/meta" not in arrays:  # files written before Tissue.to_arrays kept this in the file's meta
        arrays["tissue/meta"] = np.array(json.dumps({k: meta[k] for k in ("normal_rule", "link_defaults")
                                                     if k in meta}))
    tissue = Tissue.from_arrays(arrays, "tissue/")
    loads = Loads.from_arrays(tissue, arrays, "loads/") if "loads/forces" in arrays else None
    return {"tissue": tissue, "loads": loads, "meta": meta}
