"""Fingerprints of Newton, RK4 and plastic trajectories, for refactors that must not change a bit.

Each case is run with every BLAS/OpenMP pool pinned to one thread. A case's
fingerprint is a SHA-256 of its final state and history (exact: compared
only on the platform, i.e. BLAS build and CPU kernel, it was recorded on)
plus iteration/event counts and rounded summaries (compared everywhere).

``python tests/fingerprint_cases.py --write`` records the current platform's
entry in ``fingerprints.json`` (do that only for a commit whose trajectories
are the reference, and say so in the commit message).
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

import numpy as np

import equitissue as et
from equitissue.solvers import threads

STORE = Path(__file__).with_name("fingerprints.json")


def _digest(*arrays) -> str:
    m = hashlib.sha256()
    for a in arrays:
        m.update(np.ascontiguousarray(np.asarray(a)).tobytes())
    return m.hexdigest()[:16]


def _summary(tissue) -> list[float]:
    r = tissue.positions
    return [float(r.sum()), float((r * r).sum()), float(tissue.orientations.sum())]


def _newton_cases() -> dict:
    s = et.random_sheet(200, seed=3, k1=0.01, k2=0.01)
    F0 = et.force_unit(s)
    cases = {
        "uniaxial_planar": (et.scenes.uniaxial(s, force=2.0 * F0), {}),
        "uniaxial_6n": (et.scenes.uniaxial(s, force=2.0 * F0), {"planar": False}),
        "shear_planar": (et.scenes.shear(s, force=3.0 * F0), {}),
        "bending_6n": (et.scenes.plate_bending(s, force=0.01 * F0), {}),
        "clamp_planar": (et.scenes.clamp(s), {}),
        "load_stepping": (et.scenes.shear(s, force=8.0 * F0), {"continuation": True}),
        "superlu": (et.scenes.uniaxial(s, force=1.0 * F0), {"linear_solver": "superlu"}),
        "plain_newton": (et.scenes.uniaxial(s, force=1.0 * F0), {"workspace": et.Workspace(reuse_factor=False)}),
    }
    out = {}
    for name, (loads, kw) in cases.items():
        r = et.equilibrate(s, loads, **kw)
        out[name] = {"digest": _digest(r.tissue.positions, r.tissue.orientations, r.history),
                     "iterations": r.iterations, "reason": r.reason.name, "summary": _summary(r.tissue)}
    small = et.random_sheet(60, seed=1, k1=0.05, k2=0.05)
    r = et.equilibrate(small, et.scenes.uniaxial(small, force=et.force_unit(small)), method="rk4", tol=1e-6)
    out["rk4"] = {"digest": _digest(r.tissue.positions, r.tissue.orientations, r.history),
                  "iterations": r.iterations, "reason": r.reason.name, "summary": _summary(r.tissue)}
    return out


def _hard_steps():
    """A creep run whose re-equilibrations need negative-curvature escapes and continuation."""
    s = et.random_sheet(100, seed=2, k1=0.01, k2=0.01)
    loads = et.scenes.uniaxial(s, force=2.5 * et.force_unit(s))
    start = et.equilibrate(s, loads).tissue
    return et.Plasticity(et.PlasticityParams(max_iter=6)).run(start, loads, events=80, seed=3, progress=False,
                                                             observe=et.Observers(interval=0.5))


def _plastic_cases() -> dict:
    s = et.random_sheet(120, seed=5, k1=0.01, k2=0.01)
    stretched = et.equilibrate(s, et.scenes.uniaxial(s, force=1.5 * et.force_unit(s))).tissue
    runs = {
        "clamped": et.Plasticity(et.PlasticityParams()).run(
            stretched, et.scenes.clamp(stretched), events=150, seed=2, progress=False,
            observe=et.Observers(interval=0.5)),
        "free_intercalation": et.Plasticity(et.PlasticityParams(alpha=1.0)).run(
            s, None, events=150, seed=4, progress=False),
        "hard_steps": _hard_steps(),
    }
    out = {}
    for name, run in runs.items():
        t = run.tissue
        logs = [run.events[k] for k in sorted(run.events) if k != "wall"]
        samples = [run.samples[k] for k in sorted(run.samples)]
        out[name] = {"digest": _digest(t.positions, t.orientations, t.links, t.rest_length, *logs, *samples),
                     "events": run.n_events, "steps": run.n_steps, "summary": _summary(t),
                     "links": int(t.n_links)}
    return out


def compute() -> dict:
    """Every case's fingerprint, all pools pinned to one thread."""
    with threads.limited(1):
        return {"newton": _newton_cases(), "plastic": _plastic_cases()}


def platform_key() -> str:
    """BLAS/OpenMP builds and CPU kernels plus numpy and scipy versions."""
    import scipy

    return json.dumps({"numpy": np.__version__, "scipy": scipy.__version__, "pools": threads.platform()},
                      sort_keys=True)


if __name__ == "__main__":
    if "--write" not in sys.argv:
        print(json.dumps(compute(), indent=1))
        raise SystemExit(0)
    store = json.loads(STORE.read_text()) if STORE.exists() else {"platforms": []}
    key = platform_key()
    store["platforms"] = [p for p in store["platforms"] if p["key"] != key]
    store["platforms"].append({"key": key, "cases": compute()})
    STORE.write_text(json.dumps(store, indent=1) + "\n")
    print(f"recorded {STORE} for this platform")
