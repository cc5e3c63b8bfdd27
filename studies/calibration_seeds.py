"""Calibration between seeds: how much the inferred k1, k2, k3 move from one random sheet to another.

For each target set (below) the calibration (:func:`equitissue.calibrate`) is
repeated on random sheets of the same size with different seeds, each without
its own spread estimate; the standard deviation over seeds of log k is the
measured seed-to-seed uncertainty (over the seeds whose sheet reaches the
target: near nu2D's k1 -> 0 limit some sheets cannot, and are counted). Beside it, the uncertainty that one
calibration predicts from the spread of its targets over its 4 further sheets
(``Calibration.uncertainty``, sensitivity based), with its condition number.

Run: ``python studies/calibration_seeds.py [--quick] [--scheduler ADDR] [--workers N] [--out DIR]``
Writes ``results/calibration_seeds/`` (``--quick``: ``results/quick/calibration_seeds/``):
``runs.jsonl``, ``runs.csv``, ``summary.csv`` (one row per target set) and
``calibration_seeds.png`` (:mod:`common`); prints a table.
"""

from __future__ import annotations

import sys
import time
import warnings
from pathlib import Path

import numpy as np

import equitissue as et

sys.path.insert(0, str(Path(__file__).resolve().parent))
import common  # noqa: E402

NAME = "calibration_seeds"
#: Target sets: name -> calibrate() keywords (model units unless cell_size is given).
CASES = {
    "nu2D=0.30": dict(nu2D=0.30),
    "nu2D=0.28": dict(nu2D=0.28),
    "nu2D=0.25": dict(nu2D=0.25),
    "nu2D=0.00": dict(nu2D=0.0),
    "E2D=1.3": dict(E2D=1.3),
    "epiblast E=1kPa w=30um": dict(E=1e3, thickness=30e-6, cell_size=10e-6),
    "nu2D=0.25 w=1": dict(nu2D=0.25, thickness=1.0),
}
PARAMETERS = ("k1_over_k3", "k2_over_k3", "k3")


def task(case: str, seed: int, n: int, spread: int) -> dict:
    """One calibration of ``CASES[case]`` on ``random_sheet(n, seed)``; ``spread`` further sheets.
    A target this sheet cannot reach (``CalibrationError``) is recorded as ``reachable=False``."""
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", et.CalibrationWarning)
        try:
            c = et.calibrate(**CASES[case], n=n, seed=seed, spread_sheets=spread)
        except et.CalibrationError as err:
            return dict(reachable=False, error=str(err), converged=False, k1_over_k3=float("nan"),
                        k2_over_k3=float("nan"), k3=float("nan"), wall_time=time.perf_counter() - t0)
    out = dict(reachable=True, k1_over_k3=c.k1_over_k3, k2_over_k3=c.k2_over_k3, k3=c.k3 if "E" in CASES[case] or
               "E2D" in CASES[case] else float("nan"), converged=c.converged, condition=c.condition,
               iterations=c.iterations, wall_time=time.perf_counter() - t0)
    out.update({f"predicted_{k}": v for k, v in c.uncertainty.items() if k in PARAMETERS})
    return out


def grid(quick: bool) -> list[dict]:
    """Every case on ``seeds`` sheets; the first seed also predicts its uncertainty."""
    n, seeds, cases = (120, 3, ("nu2D=0.25", "E2D=1.3")) if quick else (400, 10, tuple(CASES))
    return [dict(case=c, seed=s, n=n, spread=4 if s == 0 else 0) for c in cases for s in range(seeds)]


def summary(records: list[dict]) -> list[dict]:
    """Per case: mean of each inferred parameter, measured factor exp(std log p) over seeds, predicted factor."""
    rows = []
    for case in dict.fromkeys(r["params"]["case"] for r in records):
        sel = [r["result"] for r in records if r["params"]["case"] == case]
        first = next(r["result"] for r in records if r["params"]["case"] == case and r["params"]["spread"])
        ok = [r for r in sel if r["reachable"]]
        row = dict(case=case, seeds=len(sel), unreachable=len(sel) - len(ok), n=records[0]["params"]["n"],
                   condition=first.get("condition", float("nan")), converged=all(r["converged"] for r in ok))
        for key in PARAMETERS:
            v = np.array([r[key] for r in ok], float)
            if len(v) > 1 and np.all(np.isfinite(v)) and f"predicted_{key}" in first:
                row[f"{key}_mean"] = float(np.exp(np.log(v).mean()))
                row[f"{key}_min"], row[f"{key}_max"] = float(v.min()), float(v.max())
                row[f"{key}_measured_factor"] = float(np.exp(np.log(v).std(ddof=1)))
                row[f"{key}_predicted_factor"] = first[f"predicted_{key}"]
        rows.append(row)
    return rows


def figure(rows: list[dict]):
    """Measured against predicted uncertainty factor, one point per case and parameter."""
    plt = common.pyplot()
    fig, ax = plt.subplots(figsize=(6.5, 5))
    for key, marker in zip(PARAMETERS, "os^", strict=True):
        pts = [(r[f"{key}_predicted_factor"] - 1, r[f"{key}_measured_factor"] - 1, r["case"]) for r in rows
               if f"{key}_predicted_factor" in r]
        if pts:
            ax.plot([p[0] for p in pts], [p[1] for p in pts], marker, ms=7, label=key.replace("_over_", "/"))
            for x, y, case in pts:
                ax.annotate(case, (x, y), fontsize=6, xytext=(3, 3), textcoords="offset points")
    lim = np.array([1e-3, 10])
    ax.plot(lim, lim, "k:", lw=1, label="measured = predicted")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("predicted factor - 1 (one calibration, 5 sheets)")
    ax.set_ylabel("measured factor - 1 (exp std log p over seeds)")
    ax.set_title(f"calibration between seeds, N = {rows[0]['n']}", fontsize=9)
    ax.legend(fontsize=7)
    fig.tight_layout()
    return fig


def table(rows: list[dict]) -> str:
    """The summary as text."""
    lines = [f"{'case':<24} {'unreach':>7} {'cond':>6} {'parameter':>11} {'mean':>10} {'min':>10} {'max':>10}"
             f" {'measured':>9} {'predicted':>9}"]
    for r in rows:
        for key in PARAMETERS:
            if f"{key}_mean" in r:
                lines.append(f"{r['case']:<24} {r['unreachable']:>7} {r['condition']:>6.3g} {key:>11}"
                             f" {r[f'{key}_mean']:>10.4g}"
                             f" {r[f'{key}_min']:>10.4g} {r[f'{key}_max']:>10.4g}"
                             f" {r[f'{key}_measured_factor']:>9.4g} {r[f'{key}_predicted_factor']:>9.4g}")
    return "\n".join(lines)


def run(quick: bool = False, out: Path | None = None, *, scheduler=None, workers: int | None = None,
        quiet: bool = False) -> dict:
    """Run the study (:mod:`common` outputs).

    Parameters
    ----------
    quick : bool
        Two cases on three N = 120 sheets (seconds) instead of seven cases on ten N = 400 sheets.
    out : Path, optional
        Output folder (default ``results/calibration_seeds/``, quick ``results/quick/calibration_seeds/``).
    scheduler, workers, quiet
        Sweep options (:func:`equitissue.sweep.run_sweep`).

    Returns
    -------
    dict
        ``records``, ``rows`` (one per case), and ``out``, ``png``, ``files``, ``wall_time``.
    """
    study = common.Study(NAME, quick, out)
    records = study.sweep(task, grid(quick), scheduler=scheduler, workers=workers, quiet=quiet)
    rows = summary(records)
    study.table(rows, "summary")
    study.figure(figure(rows))
    return study.result(records=records, rows=rows)


def main(argv: list[str] | None = None) -> dict:
    """Command line: ``--quick``, ``--out``, ``--scheduler``, ``--workers``; prints the table."""
    args = common.parser(__doc__).parse_args(argv)
    res = run(**common.sweep_options(args))
    print(table(res["rows"]))
    common.print_done(res)
    return res


if __name__ == "__main__":
    main()
