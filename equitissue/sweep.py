"""Parameter sweeps and replicate ensembles, locally or on a Dask cluster.

One runner for every study: :func:`run_sweep` calls ``task(**p)`` for each
parameter dict ``p`` on a local process pool (default) or, given a scheduler
address or a :class:`dask.distributed.Client`, on a Dask cluster; the same
sweep runs unchanged on either. Each finished point is appended at once to a
JSON-lines file as ``{"params": p, "result": r}`` (flushed and fsynced), so
a sweep that is killed keeps its finished points, and running it again
computes only the missing ones (and those written by another library
version). Local workers end themselves when the sweep process dies, even
by SIGKILL.

Example
-------
>>> from equitissue.sweep import run_sweep, to_csv            # doctest: +SKIP
>>> records = run_sweep(my_task, [{"k1": k, "seed": s} for k in ks for s in range(5)],
...                     "results/my_sweep.jsonl")             # doctest: +SKIP
>>> to_csv(records, "results/my_sweep.csv")                    # doctest: +SKIP

Run the same sweep on a cluster: ``run_sweep(..., scheduler="tcp://host:8786")``.
"""

from __future__ import annotations

import csv
import json
import math
import multiprocessing
import os
import traceback
import warnings
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from .io.progress import progress

__all__ = ["SweepError", "canonical", "load_records", "run_sweep", "summarise", "to_csv"]


class SweepError(RuntimeError):
    """Some tasks of a sweep raised. The other points were computed and saved.

    Parameters
    ----------
    failures : list of (dict, str)
        Parameters and formatted traceback of each failed task (at least one);
        the message names the count and the first failure.

    Attributes
    ----------
    failures : list of (dict, str)
        Parameters and formatted traceback of each failed task.
    """

    def __init__(self, failures: list[tuple[dict, str]]) -> None:
        self.failures = failures
        first_p, first_tb = failures[0]
        super().__init__(f"{len(failures)} task(s) failed; first params {canonical(first_p)}:\n{first_tb}")


def _jsonable(value):
    """JSON default for numpy scalars and arrays."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


def canonical(params: dict) -> str:
    """The key a point is identified by: JSON with sorted keys, no spaces.

    Parameters
    ----------
    params : dict
        JSON-serialisable keyword arguments of one point (numpy scalars and
        arrays are converted).

    Returns
    -------
    str
        The canonical JSON text.

    Raises
    ------
    TypeError
        A value is not JSON serialisable.
    """
    return json.dumps(params, sort_keys=True, separators=(",", ":"), default=_jsonable, allow_nan=True)


def _roundtrip(value):
    return json.loads(json.dumps(value, default=_jsonable, allow_nan=True))


def load_records(out: str | os.PathLike) -> dict[str, dict]:
    """Finished points in a sweep file, keyed by :func:`canonical` params.

    A last line cut short (the process was killed while writing) is dropped
    from the file, so appending continues on a fresh line.

    Parameters
    ----------
    out : path
        The JSON-lines sweep file; a missing file holds no points.

    Returns
    -------
    dict
        ``{canonical(params): {"params": ..., "result": ...}}``; a later line
        for the same params replaces an earlier one.
    """
    path = Path(out)
    if not path.exists():
        return {}
    data = path.read_bytes()
    end = data.rfind(b"\n") + 1
    if end < len(data):  # partial last line
        with open(path, "r+b") as fh:
            fh.truncate(end)
    records = {}
    for line in data[:end].decode().splitlines():
        if line.strip():
            rec = json.loads(line)
            records[canonical(rec["params"])] = rec
    return records


def _append(fh, record: dict) -> None:
    fh.write(json.dumps(record, default=_jsonable, allow_nan=True) + "\n")
    fh.flush()
    os.fsync(fh.fileno())


def _call(task: Callable[..., dict], params: dict) -> dict:
    return task(**params)


def _exit_with_parent(parent: int, interval: float = 0.2) -> None:
    """Worker initialiser: a daemon thread ends this worker once ``parent`` is gone.

    A sweep killed with SIGKILL cannot stop its pool; without this the
    workers (and, through them, multiprocessing's resource tracker) would
    run on. The thread polls ``os.getppid()`` every ``interval`` s.
    """
    import threading
    import time

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(interval)
        os._exit(1)

    threading.Thread(target=watch, name="equitissue-parent-watch", daemon=True).start()


#: Thread-pool variables set to 1 for the local workers (unless the user set them): one BLAS
#: thread per worker, as many workers as cores, instead of cores x cores threads spinning.
_THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


@contextmanager
def _single_threaded_children():
    added = [v for v in _THREAD_VARIABLES if v not in os.environ]
    os.environ.update(dict.fromkeys(added, "1"))
    try:
        yield
    finally:
        for v in added:
            os.environ.pop(v, None)


def _local(task, pending: list[dict], workers: int | None) -> Iterable[tuple[dict, dict | None, str | None]]:
    # "spawn": fresh interpreters. Forking a process that runs threads (a progress monitor, an earlier
    # pool's feeder, BLAS) can deadlock the children on a lock held at the fork.
    context = multiprocessing.get_context("spawn")
    with _single_threaded_children(), \
            ProcessPoolExecutor(max_workers=workers or os.cpu_count(), mp_context=context,
                                initializer=_exit_with_parent, initargs=(os.getpid(),)) as pool:
        futures = {pool.submit(_call, task, p): p for p in pending}
        for fut in as_completed(futures):
            exc = fut.exception()
            if exc is None:
                yield futures[fut], fut.result(), None
            else:
                yield futures[fut], None, "".join(traceback.format_exception(exc))


def _dask(task, pending: list[dict], scheduler) -> Iterable[tuple[dict, dict | None, str | None]]:
    from dask.distributed import Client
    from dask.distributed import as_completed as dask_completed

    client = scheduler if isinstance(scheduler, Client) else Client(scheduler)
    try:
        futures = {client.submit(_call, task, p, pure=False): canonical(p) for p in pending}
        params = {canonical(p): p for p in pending}
        for fut in dask_completed(list(futures)):
            p = params[futures[fut]]
            if fut.status == "finished":
                yield p, fut.result(), None
            else:
                try:
                    exc, tb = fut.exception(), fut.traceback()
                except Exception as err:  # cancelled (e.g. the worker died)
                    exc, tb = err, None
                yield p, None, "".join(traceback.format_exception(type(exc), exc, tb))
            fut.release()
    finally:
        if client is not scheduler:
            client.close()


def _version() -> str:
    from . import __version__

    return __version__


def _current(records: dict[str, dict], path: Path) -> dict[str, dict]:
    """The finished points computed by this library version; a warning names the others (recomputed)."""
    version = _version()
    stale = [r for r in records.values() if r.get("equitissue") != version]
    if stale:
        found = sorted({str(r.get("equitissue", "an unrecorded version")) for r in stale})
        warnings.warn(f"{path}: {len(stale)} finished point(s) were computed by equitissue {', '.join(found)}, "
                      f"not {version}: they are recomputed", stacklevel=3)
    return {k: r for k, r in records.items() if r.get("equitissue") == version}


def run_sweep(task: Callable[..., dict], params: Sequence[dict], out: str | os.PathLike, *, scheduler=None,
              workers: int | None = None, quiet: bool = False) -> list[dict]:
    """Run ``task(**p)`` for every ``p`` in ``params``, streaming results to ``out``.

    Parameters
    ----------
    task : callable
        A picklable top-level function returning a JSON-serialisable dict
        (numpy scalars and arrays are converted). The local pool starts
        fresh interpreters ("spawn"), so the task's module must be
        importable (a script's ``__main__`` is, with an ``if __name__ ==
        "__main__"`` guard); Dask pickles it with cloudpickle.
    params : sequence of dict
        JSON-serialisable keyword arguments, one dict per point. Duplicates
        are computed once.
    out : path
        JSON-lines file (``.jsonl``). Each finished point is appended as one
        line ``{"params": p, "result": r, "equitissue": version}``, flushed
        and fsynced. Points already in the file (same :func:`canonical`
        params, written by this library version) are not recomputed; points
        of another version are recomputed, with a warning. Anything else
        that changes the results (a tolerance, a solver setting) must be one
        of the params to be told apart.
    scheduler : str or dask.distributed.Client, optional
        Run on a Dask cluster: a scheduler address (``"tcp://host:8786"``) or
        a client. Default: a local :class:`~concurrent.futures.ProcessPoolExecutor`.
    workers : int, optional
        Local pool size (default ``os.cpu_count()``); ignored with ``scheduler``.
        The local workers run with ``OPENBLAS_NUM_THREADS``, ``OMP_NUM_THREADS``
        and ``MKL_NUM_THREADS`` set to 1 unless already set.
    quiet : bool
        No progress bar (there is none either when stderr is not a terminal).

    Returns
    -------
    list of dict
        The records ``{"params": p, "result": r, "equitissue": version}`` in
        the order of ``params``, as read back from JSON (identical whichever
        backend computed them).

    Raises
    ------
    SweepError
        After all other points are done and saved, if some tasks raised.
    TypeError
        ``task`` is not callable or a point of ``params`` is not a dict (nothing is run).
    """
    if not callable(task):
        raise TypeError(f"run_sweep: task must be a callable task(**params) -> dict, not {type(task).__name__}")
    bad = next((i for i, p in enumerate(params) if not isinstance(p, dict)), None)
    if bad is not None:
        raise TypeError(f"run_sweep: params[{bad}] must be a dict of keyword arguments, not "
                        f"{type(params[bad]).__name__}")
    path = Path(out)
    path.parent.mkdir(parents=True, exist_ok=True)
    done = _current(load_records(path), path)
    keys = [canonical(p) for p in params]
    pending = list({k: _roundtrip(p) for k, p in zip(keys, params, strict=True) if k not in done}.values())
    failures: list[tuple[dict, str]] = []
    if pending:
        runner = _local(task, pending, workers) if scheduler is None else _dask(task, pending, scheduler)
        with open(path, "a") as fh, progress(len(pending), path.stem, quiet=quiet, unit="task") as bar:
            for p, result, error in runner:
                if error is not None:
                    failures.append((p, error))
                else:
                    record = _roundtrip({"params": p, "result": result, "equitissue": _version()})
                    _append(fh, record)
                    done[canonical(p)] = record
                bar.update()
    if failures:
        raise SweepError(failures)
    return [done[k] for k in keys]


def _flatten(prefix: str, value, row: dict) -> None:
    """Flatten nested dicts into ``a.b`` columns; lists become JSON strings."""
    if isinstance(value, dict):
        for k, v in value.items():
            _flatten(f"{prefix}.{k}" if prefix else str(k), v, row)
    elif isinstance(value, list | tuple):
        row[prefix] = json.dumps(value, default=_jsonable)
    else:
        row[prefix] = value


def to_csv(results: Iterable[dict], path: str | os.PathLike) -> Path:
    """Write sweep records as a CSV table.

    One row per point, the params' columns first, then the result's (nested
    dicts as ``a.b``, lists as JSON).

    ``results`` are records ``{"params": ..., "result": ...}`` as returned by
    :func:`run_sweep`, or plain dicts (flattened as they are). A result key
    equal to a param key is written as ``result.<key>``.

    Parameters
    ----------
    results : iterable of dict
        Sweep records or plain dicts.
    path : path
        The CSV file to write (parent directories are created; overwritten).
        Missing values are empty cells, NaN is written ``nan``.

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    rows, columns = [], {}
    for rec in results:
        row: dict = {}
        if {"params", "result"} <= set(rec):
            _flatten("", rec["params"], row)
            res: dict = {}
            _flatten("", rec["result"], res)
            row.update({(f"result.{k}" if k in row else k): v for k, v in res.items()})
        else:
            _flatten("", rec, row)
        rows.append(row)
        columns.update(dict.fromkeys(row))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(columns), restval="")
        writer.writeheader()
        for row in rows:
            writer.writerow({k: ("nan" if isinstance(v, float) and math.isnan(v) else v) for k, v in row.items()})
    return path


def summarise(records: Iterable[dict], by: Sequence[str], values: Sequence[str]) -> list[dict]:
    """Mean and spread of result ``values`` over records grouped by the params ``by``.

    Groups are e.g. the replicates over seeds: one row per group, sorted,
    with ``<v>_mean``, ``<v>_std`` (sample standard deviation, 0 for one
    record), ``<v>_sem`` (standard error of the mean) and ``count``. NaN
    results are ignored.

    Parameters
    ----------
    records : iterable of dict
        Records ``{"params": ..., "result": ...}`` (as from :func:`run_sweep`).
    by : sequence of str
        Parameter names to group by (a missing parameter groups as None).
    values : sequence of str
        Result keys to summarise (numeric; missing / None entries skipped).

    Returns
    -------
    list of dict
        One row per group: the ``by`` values, ``count`` (records in the
        group) and ``<v>_mean``, ``<v>_std``, ``<v>_sem`` for each value, in
        the units of that result.
    """
    groups: dict[tuple, list[dict]] = {}
    for rec in records:
        key = tuple(rec["params"].get(b) for b in by)
        groups.setdefault(key, []).append(rec["result"])
    rows = []
    for key in sorted(groups, key=lambda k: tuple((v is None, v) for v in k)):
        row = dict(zip(by, key, strict=True))
        row["count"] = len(groups[key])
        for v in values:
            x = np.array([r[v] for r in groups[key] if r.get(v) is not None], float)
            x = x[np.isfinite(x)]
            std = float(x.std(ddof=1)) if len(x) > 1 else 0.0
            row[f"{v}_mean"] = float(x.mean()) if len(x) else float("nan")
            row[f"{v}_std"] = std
            row[f"{v}_sem"] = std / np.sqrt(len(x)) if len(x) else float("nan")
        rows.append(row)
    return rows
