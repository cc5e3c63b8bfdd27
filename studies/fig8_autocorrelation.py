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

    .venv/bin/python studies/fig8_autocorrelation.py [--until 600] [--spread 0.05] [--quick]

Writes results/fig8_autocorrelation/spread<spread>/{checkpoint.npz, run/
(samples.npz, ...), ct.csv, cr.csv, summary.csv, fig8.png}.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

import equitissue as et
from equitissue.plasticity import Plasticity, PlasticityParams
from equitissue.plasticity.observers import Observers
from equitissue.sweep import to_csv

OUT = Path(__file__).resolve().parent.parent / "results" / "fig8_autocorrelation"
LAGS = (10, 30, 100)  # Delta t (s)


def simulate(n: int, until: float, out: Path, spread: float) -> Path:
    """Run (or resume) the plasticity run; returns the results directory.
    ``spread``: stationary rest-length spread / d0 setting the noise ``sigma``
    of eq ``linklength`` (default 0.05, the PlasticityParams default)."""
    ck, res = out / "checkpoint.npz", out / "run"
    if (res / "samples.npz").exists():
        with np.load(res / "samples.npz") as s:
            if s["time"][-1] >= until:
                return res
    if ck.exists():
        Plasticity.resume(ck, until=until, out=res)
    else:
        sheet = et.random_sheet(n, seed=1)
        d0 = float(sheet.rest_length.mean())
        params = PlasticityParams(sigma=2 * PlasticityParams.relaxation_rate * (spread * d0) ** 2)
        Plasticity(params).run(sheet, until=until, seed=1, observe=Observers(interval=1.0),
                                           checkpoint=ck, checkpoint_every=10**9, checkpoint_seconds=120.0,
                                           out=res)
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


def analyse(res: Path, dest: Path) -> list[dict]:
    with np.load(res / "samples.npz") as s:
        x, times = s["positions"][:, :, :2], s["time"]
    dt = float(times[1] - times[0])
    rows, ct_rows, cr_rows = [], [], []
    for lag_s in LAGS:
        lag = int(round(lag_s / dt))
        v = velocities(x, lag, dt)
        V = v - v.mean(axis=0)
        max_lag = min(len(v) // 2, 400)
        row = dict(delta_t=lag_s, samples=len(v), duration=float(times[-1]),
                   centroid_speed=float(np.linalg.norm(v.mean(axis=1), axis=1).mean()),
                   speed_rms=float(np.sqrt((v**2).sum(-1).mean())),
                   drift_rms=float(np.sqrt((v.mean(0) ** 2).sum(-1).mean())))
        for name, phi in (("v", v), ("V", V)):
            ct = temporal(phi, max_lag)
            r, cr = spatial(phi, x[: len(phi)], 0.5, 20.0, 5)
            row[f"tau_{name}"] = crossing(ct) * dt
            row[f"Ct_{name}_at_60s"] = float(ct[int(60 / dt)]) if len(ct) > 60 / dt else float("nan")
            row[f"Cr_{name}_at_r10"] = float(cr[np.argmin(np.abs(r - 10.0))])
            row[f"Cr_{name}_at_r1"] = float(cr[np.argmin(np.abs(r - 1.0))])
            ct_rows += [dict(delta_t=lag_s, field=name, tau=k * dt, Ct=float(c)) for k, c in enumerate(ct)]
            cr_rows += [dict(delta_t=lag_s, field=name, r=float(rr), Cr=float(c)) for rr, c in zip(r, cr, strict=True)]
        rows.append(row)
    to_csv(ct_rows, dest / "ct.csv")
    to_csv(cr_rows, dest / "cr.csv")
    to_csv(rows, dest / "summary.csv")
    return rows


def plot(dest: Path) -> None:
    import csv

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with open(dest / "ct.csv") as fh:
        ct = list(csv.DictReader(fh))
    with open(dest / "cr.csv") as fh:
        cr = list(csv.DictReader(fh))
    fig, axes = plt.subplots(2, 2, figsize=(10, 8))
    colours = dict(zip(map(str, LAGS), ("tab:red", "tab:green", "tab:blue"), strict=True))
    for i, name in enumerate(("v", "V")):
        for lag, colour in colours.items():
            rows = [r for r in ct if r["field"] == name and r["delta_t"] == lag]
            axes[i, 0].plot([float(r["tau"]) for r in rows], [float(r["Ct"]) for r in rows], color=colour,
                            label=f"Delta t = {lag} s")
            rows = [r for r in cr if r["field"] == name and r["delta_t"] == lag]
            axes[i, 1].plot([float(r["r"]) for r in rows], [float(r["Cr"]) for r in rows], color=colour,
                            label=f"Delta t = {lag} s")
        axes[i, 0].set(xlabel="tau (s)", ylabel=f"C_t({name})", title=f"{'abcd'[2 * i]}: temporal, {name}")
        axes[i, 1].set(xlabel="r (cell sizes)", ylabel=f"C_r({name})", title=f"{'abcd'[2 * i + 1]}: spatial, {name}")
        for ax in axes[i]:
            ax.axhline(0, color="k", lw=0.5)
            ax.legend(fontsize=8)
        axes[i, 0].axhline(np.exp(-1), color="0.5", ls=":", lw=0.8)
    fig.tight_layout()
    fig.savefig(dest / "fig8.png", dpi=130)


def main() -> None:
    ap = argparse.ArgumentParser(description="Fig. 8: velocity autocorrelations")
    ap.add_argument("--quick", action="store_true", help="N = 121, 250 s")
    ap.add_argument("--until", type=float, default=600.0)
    ap.add_argument("--spread", type=float, default=0.05, help="stationary rest-length spread / d0 (sets sigma)")
    args = ap.parse_args()
    n, until = (121, 250.0) if args.quick else (1100, args.until)
    out = OUT / f"{'quick_' if args.quick else ''}spread{args.spread:g}"
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    res = simulate(n, until, out, args.spread)
    rows = analyse(res, out)
    plot(out)
    for r in rows:
        print({k: (round(v, 4) if isinstance(v, float) else v) for k, v in r.items()})
    print(f"wall {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
