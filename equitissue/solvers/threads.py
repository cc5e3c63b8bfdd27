"""Thread pools of the dense kernels under the solvers (OpenBLAS, OpenMP).

CHOLMOD's supernodal factorisation calls OpenBLAS (and OpenMP); numpy and
scipy bring OpenBLAS copies of their own. Two facts decide how many
threads they get (measured: ``studies/BENCHMARKS.md``):

* bits: with two BLAS threads the rounding of a factorisation depends on
  the thread schedule, so runs that must repeat bit for bit (plastic runs,
  their checkpoints, the fingerprint tests) pin every pool to one thread;
* speed: on small matrices waking a second thread costs more than it
  saves; from a few 1e4 unknowns up two threads pay.

Everything goes through ``threadpoolctl`` (the maintained library for this);
no pool is touched outside :func:`limited`. CHOLMOD's own OpenMP teams are
capped at one thread once, when equitissue loads it (``equitissue/_openmp.py``);
:func:`openmp_thread_limit` reports the cap in force.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np
from threadpoolctl import ThreadpoolController, threadpool_info

from .._openmp import openmp_thread_limit

__all__ = ["SINGLE_THREAD_BELOW", "for_unknowns", "limited", "openmp_thread_limit", "platform"]

#: Below this many unknowns a second thread costs more than it saves
#: (measured by ``studies/bench_threads.py``; ``studies/BENCHMARKS.md``).
SINGLE_THREAD_BELOW = 50_000


@contextmanager
def limited(threads: int | None) -> Iterator[None]:
    """Limit every BLAS and OpenMP pool of the process to ``threads`` inside the block.

    Parameters
    ----------
    threads : int or None
        Threads per pool (>= 1); None leaves the pools as they are.

    Raises
    ------
    ValueError
        ``threads`` is not None and < 1.
    """
    if threads is None:
        yield
        return
    if int(threads) < 1:
        raise ValueError(f"threads must be >= 1 or None, not {threads!r}")
    with _controller().limit(limits=int(threads)):
        yield


_CONTROLLER: list[ThreadpoolController] = []


def _controller() -> ThreadpoolController:
    """The pools of the process, found once (0.5 ms) and kept: every library
    that matters (numpy's, scipy's and CHOLMOD's OpenBLAS, libgomp) is loaded
    when :mod:`equitissue` is imported."""
    if not _CONTROLLER:
        _CONTROLLER.append(ThreadpoolController())
    return _CONTROLLER[0]


def for_unknowns(n_unknowns: int, threads: int | str | None = "auto") -> int | None:
    """The thread limit a solve of ``n_unknowns`` runs under.

    Parameters
    ----------
    n_unknowns : int
        Unknowns of the linear systems (3 or 6 per particle).
    threads : int, "auto" or None
        ``"auto"``: 1 below :data:`SINGLE_THREAD_BELOW` unknowns, else the
        process's setting; an int: that many; None: the process's setting.

    Returns
    -------
    int or None
        For :func:`limited`.

    Raises
    ------
    ValueError
        ``threads`` is neither "auto", None nor an int >= 1.
    """
    if threads == "auto":
        return 1 if n_unknowns < SINGLE_THREAD_BELOW else None
    if threads is None:
        return None
    if isinstance(threads, bool) or not isinstance(threads, int | np.integer) or threads < 1:
        raise ValueError(f"threads must be 'auto', None or an int >= 1, not {threads!r}")
    return int(threads)


def platform() -> list[dict]:
    """The loaded BLAS / OpenMP libraries: name, version, architecture.

    Their kernels decide the last bits of a result, so fingerprints and
    checkpoints record them.

    Returns
    -------
    list of dict
        ``internal_api``, ``version`` and ``architecture`` of each pool
        (sorted, without file paths).
    """
    keep = ("internal_api", "version", "architecture")
    rows = [{k: info.get(k) for k in keep} for info in threadpool_info()]
    return sorted(rows, key=lambda r: tuple(str(r[k]) for k in keep))
