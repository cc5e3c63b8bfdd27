"""Progress bars (tqdm) for long runs: Gillespie runs, sweeps, benchmarks.

A bar is shown only when it helps: on a terminal (standard error is a
TTY), tqdm installed, and not silenced by ``quiet=True`` or the environment
variable ``EQUITISSUE_QUIET=1`` (set by the command line's ``--quiet``).
Otherwise :func:`progress` returns a do-nothing object with the same
methods, so callers never branch. Diagnostics go to :mod:`logging`
(logger ``"equitissue"``), never to bars or prints.
"""

from __future__ import annotations

import os
import sys

__all__ = ["progress", "silenced"]


def silenced(quiet: bool | None = None) -> bool:
    """True if bars are off: ``quiet``, ``EQUITISSUE_QUIET=1``, or stderr is not a terminal.

    Parameters
    ----------
    quiet : bool, optional
        True forces bars off; False or None defers to the environment.

    Returns
    -------
    bool
    """
    if quiet:
        return True
    if os.environ.get("EQUITISSUE_QUIET", "") not in ("", "0"):
        return True
    return not (hasattr(sys.stderr, "isatty") and sys.stderr.isatty())


class _Silent:
    """Stands in for a tqdm bar when none is shown."""

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        return None

    def update(self, n: float = 1) -> None:
        return None

    def set_postfix_str(self, s: str = "", refresh: bool = True) -> None:
        return None

    def close(self) -> None:
        return None


def progress(total: float | None, desc: str, *, quiet: bool | None = None, unit: str = "it"):
    """A tqdm bar over ``total`` (None: unknown), or a silent stand-in.

    Parameters
    ----------
    total : float or None
        Work to do, in ``unit`` (may be simulated seconds: updates may be floats).
    desc : str
        Label in front of the bar.
    quiet : bool, optional
        True: never show a bar.
    unit : str
        Unit shown in the rate.

    Returns
    -------
    tqdm.tqdm or silent stand-in
        A context manager with ``update``, ``set_postfix_str`` and ``close``.
    """
    if silenced(quiet):
        return _Silent()
    try:
        from tqdm.auto import tqdm
    except ImportError:
        return _Silent()
    return tqdm(total=total, desc=desc, unit=unit, leave=False, dynamic_ncols=True)
