"""Fig. 8: temporal and spatial autocorrelations of tissue movements.

Scene (paper, "Autocorrelation functions"): N = 1100 particles (L = 33),
stress free, no loads, isotropic plasticity (paper defaults): the movements
are driven by link remodelling and the rest-length dynamics of eq
``linklength``. Positions are sampled every second. Velocities over a lag
``Delta t`` are ``v_i(t) = (x_i(t + Delta t) - x_i(t)) / Delta t``;
fluctuations ``V_i(t) = v_i(t) - <v_i>_t``. With ``phi`` a velocity
(vector: products are dot products) and particles as the locations,

* eq ``Ct``: ``C_t(phi, tau) = <phi_i(t + tau) . phi_i(t)>_{i,t} / <|phi|^2>_{i,t}``
  (lags on the 1 s sampling grid, bin half-width 0.5 s);
* eq ``Cr``: ``C_r(phi, r) = <phi_i(t) . phi_j(t)>_{|x_i - x_j| in B(r), t} / <|phi|^2>_{i,t}``,
  i != j, bins of width 0.5, every 5th sample.

The correlation time is where ``C_t`` first falls below 1/e (linear
interpolation). ``centroid_speed`` (mean |<v_i>_i|) checks that the sheet
does not drift rigidly (``PlasticityParams.remove_rigid_motion``). The run is checkpointed and resumed if interrupted.

Run: ``python studies/fig8_autocorrelation.py [--quick] [--out DIR] [--until T] [--spread S] [--n N]``
Writes ``results/fig8_autocorrelation/spread<S>/`` (``--quick``:
``results/quick/fig8_autocorrelation/spread<S>/``): ``checkpoint.npz`` and
``run/`` (``samples.npz``, ...) of the plasticity run (a finished run is reused,
an interrupted one resumed), ``ct.csv``, ``cr.csv``, ``summary.csv`` and
``fig8_autocorrelation.png`` (:mod:`common`). Quick: N = 100, 60 s, lags
Delta t = 2, 5, 10 s (seconds).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

import equitissue as et
from equitissue.io.arguments import non_negative, positive_finite, positive_int
from equitissue.plasticity import Plasticity, PlasticityParams
from equitissue.plasticity.observers import Observers

sys.path.insert(0, str(Path(__file__).resolve().parent))
import common  # noqa: E402

NAME = "fig8_autocorrelation"
LAGS = (10, 30, 100)  # Delta t (s)
QUICK_LAGS = (2, 5, 10)


def simulate(n: int, until: float, out: Path, spread: float, quiet: bool = False) -> Path:
    """Run (or resume) the plasticity run; returns its results directory.

    Parameters
    ----------
    n : int
        Particles of the random sheet (seed 1).
    until : float
        Simulated time (s); a finished run at least this long is reused.
    out : Path
        Folder of ``checkpoint.npz`` and ``run/``.
    spread : float
        Stationary rest-length spread / d0, setting the noise ``sigma`` of eq
        ``linklength`` (0.05 is the PlasticityParams default).
    quiet : bool
        No progress bar.

    Returns
    -------
    Path
        ``out / "run"`` (``samples.npz`` with positions every second).
    """
    ck, res = out / "checkpoint.npz", out / "run"
    if (res / "samples.npz").exists():
        with np.load(res / "samples.npz") as s:
            if s["time"][-1] >= until:
                return res
    if ck.exists():
        Plasticity.resume(ck, until=until, out=res, progress=False if quiet else None)
    else:
        sheet = et.random_sheet(n, seed=1)
        d0 = float(sheet.rest_length.mean())
        params = PlasticityParams(sigma=2 * PlasticityParams.relaxation_rate * (spread * d0) ** 2)
        Plasticity(params).run(sheet, until=until, seed=1, observe=Observers(interval=1.0), checkpoint=ck,
                               checkpoint_every=10**9, checkpoint_seconds=120.0, out=res,
                               progress=False if quiet else None)
    return res


def velocities(x: np.ndarray, lag: int, dt: float) -> np.ndarray:
    """``v(t) = (x(t + lag) - x(t)) / (lag dt)``, (S - lag, N, 2)."""
    return (x[lag:] - x[:-lag]) / (lag * dt)


def temporal(phi: np.ndarray, max_lag: int) -> np.ndarray:
    """Eq ``Ct`` on the sampling grid, lags 0..max_lag."""
    norm = float(np.einsum("tij,tij->", phi, phi)) / (phi.shape[0] * phi.shape[1])
    out = np.empty(max_lag + 1)
    for k in range(max_lag + 1):
        out[k] = np.einsum("tij,tij->", phi[k:], phi[: len(phi) - k]) / ((len(phi) - k) * phi.shape[1]) / norm
    return out


def spatial(phi: np.ndarray, x: np.ndarray, width: float, r_max: float, every: int) -> tuple[np.ndarray, np.ndarray]:
    """Eq ``Cr``: bin centres and correlation, pairs i != j."""
    edges = np.arange(0.0, r_max + width, width)
    num, cnt = np.zeros(len(edges) - 1), np.zeros(len(edges) - 1)
    iu, ju = np.triu_indices(phi.shape[1], k=1)
    for t in range(0, len(phi), every):
        r = np.linalg.norm(x[t, iu] - x[t, ju], axis=1)
        b = np.searchsorted(edges, r, side="right") - 1
        ok = b < len(num)
        dots = np.einsum("ij,ij->i", phi[t, iu[ok]], phi[t, ju[ok]])
        num += np.bincount(b[ok], dots, len(num))
        cnt += np.bincount(b[ok], minlength=len(num))
    norm = float(np.einsum("tij,tij->", phi, phi)) / (phi.shape[0] * phi.shape[1])
    return 0.5 * (edges[1:] + edges[:-1]), num / np.maximum(cnt, 1) / norm


def crossing(c: np.ndarray, level: float = np.exp(-1.0)) -> float:
    """First lag (interpolated, in samples) where ``c`` drops below ``level``; NaN if never."""
    below = np.flatnonzero(c < level)
    if not len(below) or below[0] == 0:
        return float("nan")
    k = below[0]
    return float(k - 1 + (c[k - 1] - level) / (c[k - 1] - c[k]))


def _lag_row(x: np.ndarray, times: np.ndarray, lag_s: float) -> tuple[dict, list[dict], list[dict]]:
    """Summary row and C_t, C_r rows for one velocity lag ``Delta t = lag_s``."""
    dt = float(times[1] - times[0])
    lag = int(round(lag_s / dt))
    v = velocities(x, lag, dt)
    V = v - v.mean(axis=0)
    max_lag = min(len(v) // 2, 400)
    row = dict(delta_t=lag_s, samples=len(v), duration=float(times[-1]),
               centroid_speed=float(np.linalg.norm(v.mean(axis=1), axis=1).mean()),
               speed_rms=float(np.sqrt((v**2).sum(-1).mean())),
               drift_rms=float(np.sqrt((v.mean(0) ** 2).sum(-1).mean())))
    ct_rows, cr_rows = [], []
    for name, phi in (("v", v), ("V", V)):
        ct = temporal(phi, max_lag)
        r, cr = spatial(phi, x[: len(phi)], 0.5, 20.0, 5)
        row[f"tau_{name}"] = crossing(ct) * dt
        row[f"Ct_{name}_at_60s"] = float(ct[int(60 / dt)]) if len(ct) > 60 / dt else float("nan")
        row[f"Cr_{name}_at_r10"] = float(cr[np.argmin(np.abs(r - 10.0))])
        row[f"Cr_{name}_at_r1"] = float(cr[np.argmin(np.abs(r - 1.0))])
        ct_rows += [dict(delta_t=lag_s, field=name, tau=k * dt, Ct=float(c)) for k, c in enumerate(ct)]
        cr_rows += [dict(delta_t=lag_s, field=name, r=float(rr), Cr=float(c)) for rr, c in zip(r, cr, strict=True)]
    return row, ct_rows, cr_rows


def analyse(res: Path, lags: tuple = LAGS) -> tuple[list[dict], list[dict], list[dict]]:
    """Eqs ``Ct`` and ``Cr`` of the sampled positions, for each velocity lag.

    Parameters
    ----------
    res : Path
        The run's folder (``samples.npz``).
    lags : tuple of float
        Velocity lags ``Delta t`` (s), multiples of the 1 s sampling.

    Returns
    -------
    rows, ct, cr : list of dict
        One summary row per lag (correlation times in s, ``C_r`` at r = 1 and 10 cell sizes;
        ``summary.csv``), ``C_t`` against tau (s; ``ct.csv``) and ``C_r`` against r (cell
        sizes; ``cr.csv``), for the velocities ``v`` and their fluctuations ``V``.
    """
    with np.load(res / "samples.npz") as s:
        x, times = s["positions"][:, :, :2], s["time"]
    rows, ct, cr = [], [], []
    for lag_s in lags:
        row, ct_rows, cr_rows = _lag_row(x, times, lag_s)
        rows.append(row)
        ct += ct_rows
        cr += cr_rows
    return rows, ct, cr


def figure(ct: list[dict], cr: list[dict], lags: tuple = LAGS):
    """C_t and C_r of v (top) and V (bottom) for each lag (returned)."""
    plt = common.pyplot()
    fig, axes = plt.subplots(2, 2, figsize=(10, 8))
    colours = dict(zip(lags, ("tab:red", "tab:green", "tab:blue"), strict=True))
    for i, name in enumerate(("v", "V")):
        for lag, colour in colours.items():
            rows = [r for r in ct if r["field"] == name and r["delta_t"] == lag]
            axes[i, 0].plot([r["tau"] for r in rows], [r["Ct"] for r in rows], color=colour,
                            label=f"Delta t = {lag} s")
            rows = [r for r in cr if r["field"] == name and r["delta_t"] == lag]
            axes[i, 1].plot([r["r"] for r in rows], [r["Cr"] for r in rows], color=colour,
                            label=f"Delta t = {lag} s")
        axes[i, 0].set(xlabel="tau (s)", ylabel=f"C_t({name})", title=f"{'abcd'[2 * i]}: temporal, {name}")
        axes[i, 1].set(xlabel="r (cell sizes)", ylabel=f"C_r({name})", title=f"{'abcd'[2 * i + 1]}: spatial, {name}")
        for ax in axes[i]:
            ax.axhline(0, color="k", lw=0.5)
            ax.legend(fontsize=8)
        axes[i, 0].axhline(np.exp(-1), color="0.5", ls=":", lw=0.8)
    fig.tight_layout()
    return fig


def run(quick: bool = False, out: Path | None = None, *, spread: float = 0.05, until: float | None = None,
        n: int | None = None, quiet: bool = False) -> dict:
    """Run (or resume) the simulation and analyse it (:mod:`common` outputs).

    Parameters
    ----------
    quick : bool
        N = 100, 60 s, lags 2, 5, 10 s (seconds) instead of N = 1100, 600 s, lags 10, 30, 100 s.
    out : Path, optional
        Output folder (default ``results/fig8_autocorrelation/``, quick
        ``results/quick/fig8_autocorrelation/``); the run goes to its ``spread<spread>/``.
    spread : float, default 0.05
        Stationary rest-length spread / d0 (sets the noise ``sigma`` of eq ``linklength``).
    until : float, optional
        Simulated time (s; default 600, quick 60).
    n : int, optional
        Particles (default 1100, quick 100).
    quiet : bool
        No progress bar.

    Returns
    -------
    dict
        ``rows`` (one per lag), ``ct``, ``cr``, ``lags``, and ``out``, ``png``, ``files``,
        ``wall_time``.
    """
    study = common.Study(NAME, quick, out, subfolder=f"spread{spread:g}")
    lags = QUICK_LAGS if quick else LAGS
    res = simulate(n or (100 if quick else 1100), until or (60.0 if quick else 600.0), study.out, spread, quiet)
    rows, ct, cr = analyse(res, lags)
    study.table(ct, "ct")
    study.table(cr, "cr")
    study.table(rows, "summary")
    study.figure(figure(ct, cr, lags), dpi=130)
    return study.result(rows=rows, ct=ct, cr=cr, lags=lags)


def main(argv: list[str] | None = None) -> dict:
    """Command line: ``--quick``, ``--out``, ``--until``, ``--spread``, ``--n``; prints the summary."""
    parser = common.parser(__doc__, sweep=False)
    parser.add_argument("--until", type=positive_finite, default=None, help="simulated time, s (default 600, quick 60)")
    parser.add_argument("--spread", type=non_negative, default=0.05,
                        help="stationary rest-length spread / d0 (sets sigma)")
    parser.add_argument("--n", type=positive_int, default=None, help="particles (default 1100, quick 100)")
    args = parser.parse_args(argv)
    res = run(**common.sweep_options(args), spread=args.spread, until=args.until, n=args.n)
    common.print_rows(res["rows"], 4)
    common.print_done(res)
    return res


if __name__ == "__main__":
    main()
