"""CHOLMOD's OpenMP teams: one thread, fixed before CHOLMOD loads.

Debian's CHOLMOD (SuiteSparse 5.12) wraps small copy and assembly loops of
its supernodal factorisation in OpenMP parallel regions with a fixed team
size (a ``num_threads`` clause, which neither ``omp_set_num_threads`` nor
threadpoolctl can lower). Every such region wakes and joins a second thread:
7,000-14,000 wake-ups per refactorisation of a 1e4-cell planar sheet, which
made it 1.5-1.9x slower when the other core was busy and 3.3-3.4x when it was
idle (each wake-up then goes to a sleeping virtual CPU; measured in
``studies/BENCHMARKS.md``, "CHOLMOD's OpenMP teams"). That was the
factorisation's "slow state" of earlier benchmarks.

Only OpenMP's thread-limit setting caps those teams, and libgomp reads it
once, from ``OMP_THREAD_LIMIT``, when the library loads. So importing this
module (the first thing :mod:`equitissue` does) calls
:func:`limit_cholmod_teams`, which sets ``OMP_THREAD_LIMIT=1`` just for the moment
CHOLMOD (and with it libgomp) is loaded and then restores the environment.
A user's own ``OMP_THREAD_LIMIT`` is respected. The dense BLAS inside
CHOLMOD runs on OpenBLAS's own threads and is not affected:
:mod:`equitissue.solvers.threads` still governs it.
"""

from __future__ import annotations

import ctypes
import os
import warnings

__all__ = ["limit_cholmod_teams", "openmp_thread_limit"]

_VARIABLE = "OMP_THREAD_LIMIT"


def limit_cholmod_teams() -> None:
    """Load CHOLMOD with OpenMP teams limited to one thread (module docstring).

    Warns (``RuntimeWarning``) when libgomp was loaded earlier without the
    limit, for then it can no longer be set in this process.
    """
    user_set = _VARIABLE in os.environ
    already_loaded = _libgomp_loaded()
    if not user_set:
        os.environ[_VARIABLE] = "1"
    try:
        from sksparse import cholmod  # noqa: F401  (loads libcholmod and libgomp)
    except ImportError:  # pragma: no cover - the solvers report the missing backend
        pass
    finally:
        if not user_set:
            del os.environ[_VARIABLE]
    if user_set or not already_loaded:
        return
    limit = openmp_thread_limit()
    if limit is not None and limit > 1:
        warnings.warn(
            "libgomp was loaded before equitissue, so CHOLMOD's OpenMP teams are not "
            f"limited to one thread (thread limit {limit}), which makes factorisations "
            "1.5-3.4x slower; set OMP_THREAD_LIMIT=1 in the environment or import "
            "equitissue first",
            RuntimeWarning,
            stacklevel=3,
        )


def openmp_thread_limit() -> int | None:
    """OpenMP's thread limit in this process (``omp_get_thread_limit``).

    Returns
    -------
    int or None
        None when libgomp is not loaded.
    """
    if not _libgomp_loaded():
        return None
    return int(ctypes.CDLL("libgomp.so.1").omp_get_thread_limit())


def _libgomp_loaded() -> bool:
    """Whether libgomp is mapped into this process (``/proc/self/maps``)."""
    try:
        with open("/proc/self/maps") as maps:
            return any("libgomp" in line for line in maps)
    except OSError:
        return False


limit_cholmod_teams()
