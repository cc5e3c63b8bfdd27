"""What every figure study (``studies/fig*_*.py``) shares: output folders,
sweep -> CSV -> summary -> figure, and the command line.

Every figure script has the same shape::

    run(quick: bool = False, out: Path | None = None, *, scheduler=None, workers=None,
        quiet=False, ...) -> dict
    main(argv: list[str] | None = None) -> dict      # --quick, --out, --scheduler, --workers

and the same outputs, in one folder per script (:func:`output_dir`):

* ``results/<script name>/`` for the full run, ``results/quick/<script name>/``
  for ``--quick``, so a quick run never overwrites a full run's files
  (``--out`` chooses another folder);
* ``runs.jsonl``: the sweep records, one line per finished point, written as
  they finish (a killed sweep keeps them; running it again computes only the
  missing points, :func:`equitissue.sweep.run_sweep`);
* ``runs.csv``: one row per point, its parameters and scalar results (series
  stay in ``runs.jsonl``);
* ``summary.csv``: one row per group of replicates, the numbers
  ``studies/RESULTS.md`` reports;
* further tables of a study (e.g. ``series.csv``) and the figure
  ``<script name>.png``.

``run`` returns a dict with at least ``rows`` (the summary), ``out`` (the
folder), ``png`` (the figure) and ``wall_time`` (seconds).
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path

from equitissue.io.arguments import positive_int
from equitissue.sweep import run_sweep, summarise, to_csv

#: Root of the studies' outputs: ``results/`` of the repository.
RESULTS = Path(__file__).resolve().parent.parent / "results"


def output_dir(name: str, quick: bool, out: Path | None = None) -> Path:
    """The folder a study writes to, created.

    Parameters
    ----------
    name : str
        The script name, e.g. ``"fig2_uniaxial"``.
    quick : bool
        Quick (smoke) run: default folder ``RESULTS/quick/<name>``.
    out : Path, optional
        Explicit folder; default ``RESULTS/<name>`` (full run).

    Returns
    -------
    Path
        The folder (created if missing).

    Raises
    ------
    ValueError
        A quick run was pointed at the full run's default folder.
    """
    full = RESULTS / name
    if out is None:
        out = RESULTS / "quick" / name if quick else full
    out = Path(out)
    if quick and out.resolve() == full.resolve():
        raise ValueError(f"a quick run would overwrite the full run's outputs in {full}")
    out.mkdir(parents=True, exist_ok=True)
    return out


def _scalars(record: dict) -> dict:
    """A sweep record with only the scalar results (lists and arrays dropped)."""
    result = {k: v for k, v in record["result"].items() if not isinstance(v, list | tuple | dict)}
    return {"params": record["params"], "result": result}


def pyplot():
    """``matplotlib.pyplot`` on the non-interactive Agg backend (files only).

    Returns
    -------
    module
        ``matplotlib.pyplot``.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


class Study:
    """One run of a figure script: its folder, its files, its clock.

    Parameters
    ----------
    name : str
        The script name (folder and figure name).
    quick : bool
        Quick run (separate default folder, :func:`output_dir`).
    out : Path, optional
        Explicit output folder.
    subfolder : str, optional
        Write into this subfolder of it (e.g. one per noise level).
    """

    def __init__(self, name: str, quick: bool = False, out: Path | None = None, subfolder: str | None = None) -> None:
        self.name, self.quick = name, quick
        self.out = output_dir(name, quick, out)
        if subfolder:
            self.out = self.out / subfolder
            self.out.mkdir(parents=True, exist_ok=True)
        self.files: list[Path] = []
        self._t0 = time.perf_counter()

    @property
    def png(self) -> Path:
        """The figure file, ``<out>/<name>.png``."""
        return self.out / f"{self.name}.png"

    def path(self, filename: str) -> Path:
        """A file in the output folder.

        Parameters
        ----------
        filename : str
            File name, e.g. ``"series.csv"``.

        Returns
        -------
        Path
            ``<out>/<filename>``.
        """
        return self.out / filename

    def sweep(self, task: Callable[..., dict], params: Sequence[dict], *, scheduler=None,
              workers: int | None = None, quiet: bool = False) -> list[dict]:
        """Run ``task`` over ``params`` into ``runs.jsonl`` (resumable) and write ``runs.csv``.

        Parameters
        ----------
        task : callable
            Top-level function of the study module, ``task(**p) -> dict``.
        params : sequence of dict
            One dict per point.
        scheduler : str or dask.distributed.Client, optional
            Dask cluster; default a local process pool.
        workers : int, optional
            Local pool size (default: all cores).
        quiet : bool
            No progress bar.

        Returns
        -------
        list of dict
            Records ``{"params": p, "result": r}`` in the order of ``params``.
        """
        records = run_sweep(task, params, self.path("runs.jsonl"), scheduler=scheduler, workers=workers,
                            quiet=quiet)
        self.files.append(self.path("runs.jsonl"))
        self.table([_scalars(r) for r in records], "runs")
        return records

    def table(self, rows: Iterable[dict], stem: str) -> Path:
        """Write ``<stem>.csv`` (:func:`equitissue.sweep.to_csv`).

        Parameters
        ----------
        rows : iterable of dict
            Plain rows or sweep records.
        stem : str
            File name without ``.csv``.

        Returns
        -------
        Path
            The CSV file.
        """
        path = to_csv(rows, self.path(f"{stem}.csv"))
        self.files.append(path)
        return path

    def summary(self, records: Iterable[dict], by: Sequence[str], values: Sequence[str]) -> list[dict]:
        """Mean, std and sem of ``values`` per group of ``by`` into ``summary.csv``.

        Parameters
        ----------
        records : iterable of dict
            Sweep records.
        by : sequence of str
            Parameters that define a group (replicates differ only in the others).
        values : sequence of str
            Result keys to summarise.

        Returns
        -------
        list of dict
            The rows (:func:`equitissue.sweep.summarise`).
        """
        rows = summarise(records, by, values)
        self.table(rows, "summary")
        return rows

    def figure(self, fig, dpi: int = 140) -> Path:
        """Save ``fig`` as ``<out>/<name>.png`` and close it.

        Parameters
        ----------
        fig : matplotlib.figure.Figure
            The figure.
        dpi : int, default 140
            Resolution.

        Returns
        -------
        Path
            The PNG file.
        """
        fig.savefig(self.png, dpi=dpi)
        pyplot().close(fig)
        self.files.append(self.png)
        return self.png

    def result(self, **values) -> dict:
        """What ``run`` returns: ``values`` plus ``out``, ``png``, ``files``, ``wall_time`` (s).

        Parameters
        ----------
        **values
            Study-specific results (at least ``rows``).

        Returns
        -------
        dict
        """
        return dict(values, out=self.out, png=self.png, files=list(self.files),
                    wall_time=time.perf_counter() - self._t0)


def parser(doc: str, *, sweep: bool = True) -> argparse.ArgumentParser:
    """The common command line: ``--quick``, ``--out`` (and ``--scheduler``, ``--workers``).

    Parameters
    ----------
    doc : str
        The script's docstring (its first line is the description).
    sweep : bool, default True
        Add the sweep options ``--scheduler`` and ``--workers``.

    Returns
    -------
    argparse.ArgumentParser
        Add the script's own options, then parse.
    """
    p = argparse.ArgumentParser(description=doc.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="small, short version (seconds); own output folder")
    p.add_argument("--out", type=Path, default=None,
                   help="output folder (default results/<script>/, with --quick results/quick/<script>/)")
    if sweep:
        p.add_argument("--scheduler", default=None, help="Dask scheduler address (default: local process pool)")
        p.add_argument("--workers", type=positive_int, default=None, help="local pool size (default: all cores)")
    return p


def sweep_options(args: argparse.Namespace) -> dict:
    """``run`` keywords from the parsed common options.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed by a :func:`parser`.

    Returns
    -------
    dict
        ``quick``, ``out`` and, if present, ``scheduler`` and ``workers``.
    """
    keys = ("quick", "out", "scheduler", "workers")
    return {k: getattr(args, k) for k in keys if hasattr(args, k)}


def print_rows(rows: Iterable[dict], digits: int = 4) -> None:
    """Print summary rows, one dict per line, floats rounded.

    Parameters
    ----------
    rows : iterable of dict
        The rows.
    digits : int, default 4
        Decimal places of floats.
    """
    for r in rows:
        print({k: (round(v, digits) if isinstance(v, float) else v) for k, v in r.items()})


def print_done(res: dict) -> None:
    """Print where the outputs went and the wall time.

    Parameters
    ----------
    res : dict
        What ``run`` returned (:meth:`Study.result`).
    """
    print(f"wrote {res['out']}/ ({', '.join(p.name for p in res['files'])}) in {res['wall_time']:.1f} s")
