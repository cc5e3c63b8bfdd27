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
no pool is touched outside :func:`limited`.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

from threadpoolctl import threadpool_info, threadpool_limits

__all__ = ["limited", "platform"]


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
    with threadpool_limits(limits=int(threads)):
        yield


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
