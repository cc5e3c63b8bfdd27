"""Atomic, verified checkpoint files (one ``.npz`` per checkpoint).

A checkpoint is a dict of numpy arrays plus a JSON-serialisable ``meta``
dict, written as an uncompressed ``.npz`` with two extra members:

``__meta__``
    ``meta`` as UTF-8 JSON bytes (uint8 array).
``__digest__``
    SHA-256 (hex, as uint8 bytes) over every array's name, dtype, shape and
    bytes, in sorted name order, and over ``__meta__``.

Writing is atomic: the file goes to ``<path>.tmp``, is flushed and
``fsync``-ed, the current checkpoint (if any) is hard-linked to
``<stem>.prev.npz`` (the previous generation, kept), then the temporary
file is renamed over ``<path>`` and the directory is ``fsync``-ed. At every
instant ``<path>`` is either the old or the new complete file; a kill
during a write leaves at most a stray ``.tmp``.

Reading verifies the zip structure, every member's CRC and the digest; any
failure raises :class:`CheckpointError` naming the file, the problem, and
the previous generation if it is present and itself valid.
"""

from __future__ import annotations

import hashlib
import json
import os
import zipfile
from pathlib import Path

import numpy as np

from ..errors import EquitissueError

__all__ = ["CheckpointError", "check_checkpoint_path", "load_checkpoint", "previous_path", "save_checkpoint"]

_META = "__meta__"
_DIGEST = "__digest__"


class CheckpointError(EquitissueError):
    """A checkpoint is missing, truncated or corrupt.

    Parameters
    ----------
    path : path
        The file that failed.
    problem : str
        What is wrong with it.
    previous : Path, optional
        The previous generation, if it exists and verifies (named in the
        message as the file to resume from).

    Attributes
    ----------
    path : Path
        The file that failed.
    previous : Path or None
        The previous generation, if it exists and verifies.
    """

    def __init__(self, path: Path, problem: str, previous: Path | None = None) -> None:
        hint = (f"; the previous checkpoint {previous} is intact: resume from it"
                if previous is not None else "; no valid previous checkpoint")
        super().__init__(f"checkpoint {path}: {problem}{hint}")
        self.path = Path(path)
        self.previous = previous


def previous_path(path: str | os.PathLike) -> Path:
    """Where the previous generation of checkpoint ``path`` is kept.

    Parameters
    ----------
    path : path
        A checkpoint file, e.g. ``out/ckpt.npz``.

    Returns
    -------
    Path
        ``<stem>.prev<suffix>`` next to it, e.g. ``out/ckpt.prev.npz``.
    """
    p = Path(path)
    return p.with_name(p.stem + ".prev" + p.suffix)


def _digest(arrays: dict[str, np.ndarray], meta_bytes: bytes) -> str:
    h = hashlib.sha256()
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(name.encode())
        h.update(str(a.dtype).encode())
        h.update(str(a.shape).encode())
        h.update(a.tobytes())
    h.update(meta_bytes)
    return h.hexdigest()


def _fsync_dir(directory: Path) -> None:
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:  # pragma: no cover - platforms without directory fds
        return
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def save_checkpoint(path: str | os.PathLike, arrays: dict[str, np.ndarray], meta: dict) -> Path:
    """Write ``arrays`` and ``meta`` to ``path`` atomically (module docstring).

    Parameters
    ----------
    path : path
        The checkpoint file (parent directories are created); an existing
        one is kept as :func:`previous_path`.
    arrays : dict of ndarray
        Named arrays (no object dtype; names ``__meta__``, ``__digest__``
        are reserved).
    meta : dict
        JSON-serialisable metadata.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    ValueError
        A reserved array name or an object array.
    TypeError
        ``meta`` is not JSON serialisable.
    """
    path = Path(path)
    check_checkpoint_path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    bad = [k for k in arrays if k in (_META, _DIGEST)]
    if bad:
        raise ValueError(f"array names {bad} are reserved")
    meta_bytes = json.dumps(meta, sort_keys=True).encode()
    members = {k: np.asarray(v) for k, v in arrays.items()}
    if any(a.dtype == object for a in members.values()):
        raise ValueError("object arrays cannot be checkpointed (no pickles)")
    digest = _digest(members, meta_bytes)
    tmp = path.with_name(path.name + ".tmp")
    try:
        with open(tmp, "wb") as fh:
            np.savez(fh, **members, **{_META: np.frombuffer(meta_bytes, np.uint8),
                                       _DIGEST: np.frombuffer(digest.encode(), np.uint8)})
            fh.flush()
            os.fsync(fh.fileno())
        if path.exists():
            prev, link = previous_path(path), path.with_name(path.name + ".prevlink")
            link.unlink(missing_ok=True)
            os.link(path, link)
            os.replace(link, prev)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)  # the last good checkpoint, if any, is untouched
        raise
    _fsync_dir(path.parent)
    return path


def check_checkpoint_path(path: str | os.PathLike | None) -> None:
    """Refuse a checkpoint path that is an existing directory, before anything is run or written.

    Parameters
    ----------
    path : path or None
        The checkpoint file (None: no checkpoints).

    Raises
    ------
    IsADirectoryError
        ``path`` is a directory (a checkpoint is a file in it).
    """
    if path is not None and Path(path).is_dir():
        raise IsADirectoryError(f"checkpoint {str(path)!r} is a directory; a checkpoint is a file, e.g. "
                                f"{str(Path(path) / 'checkpoint.npz')!r}")


def _read(path: Path) -> tuple[dict[str, np.ndarray], dict]:
    """Read and verify; raise ValueError / OSError / zipfile errors on problems."""
    with np.load(path, allow_pickle=False) as z:
        names = set(z.files)
        if _META not in names or _DIGEST not in names:
            raise ValueError("not an equitissue checkpoint (no __meta__/__digest__ member)")
        arrays = {k: z[k] for k in names - {_META, _DIGEST}}
        meta_bytes = z[_META].tobytes()
        stored = z[_DIGEST].tobytes().decode()
    if _digest(arrays, meta_bytes) != stored:
        raise ValueError("SHA-256 digest mismatch (corrupt contents)")
    return arrays, json.loads(meta_bytes)


def load_checkpoint(path: str | os.PathLike) -> tuple[dict[str, np.ndarray], dict]:
    """Read and verify a checkpoint written by :func:`save_checkpoint`.

    Parameters
    ----------
    path : path
        The checkpoint file.

    Returns
    -------
    arrays : dict of ndarray
        The saved arrays, by name.
    meta : dict
        The saved metadata.

    Raises
    ------
    CheckpointError
        Missing, truncated or corrupt file (the message names the previous
        generation when that one verifies).
    """
    path = Path(path)
    try:
        return _read(path)
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as exc:
        problem = "does not exist" if isinstance(exc, FileNotFoundError) else (
            f"unreadable, truncated or corrupt ({type(exc).__name__}: {exc})")
        prev = previous_path(path)
        good = None
        if prev.exists():
            try:
                _read(prev)
                good = prev
            except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile):
                good = None
        raise CheckpointError(path, problem, good) from None
