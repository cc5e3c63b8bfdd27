"""Fill-reducing orderings of the plasticity pattern: CHOLMOD's own against block orderings.

A plastic run assembles its stiffness matrix on a superset pattern (the links
plus every candidate pair within ``d_max (1 + pattern_margin)``), so that the
symbolic analysis survives link events. A block ordering orders the particles
and keeps each particle's unknowns together (:class:`BlockOrdering`); it was
tried in the solver in session 10 and not kept: it made leap windows 5%
faster and exact events 2-9% slower (``studies/BENCHMARKS.md``, "Block
ordering"). This study builds that matrix as
``bench_plasticity.refactor_seconds`` does (``random_sheet(n, seed=0)``, the
candidate pairs added as zero-stiffness links (``bench_plasticity.with_pattern_links``), planar 3N, the Hessian at the
start, lower triangle, a 1e-8 relative shift) and compares three orderings:
``cholmod`` (CHOLMOD's own choice on the unknowns: AMD, METIS where AMD
fills badly), ``block-amd`` and ``block-metis`` (that method on the
particle graph, expanded particle by particle, then CHOLMOD in the natural
order). Per ordering: ``nnz(L)``, the analysis (ordering included), a
numeric refactorisation, one solve (ms), BLAS pools on one thread; the three
orderings alternate within each of ``--repeat`` rounds, and the table gives
min / median / max over the rounds with the ratios of the medians to
``cholmod``, the backward error of the solve and the load average before and after.

Run: ``.venv/bin/python studies/bench_ordering.py [--repeat 3] [--sizes 1100,10000,100000]``
(``--quick``: 300 cells, one round). Writes ``ordering.csv`` to
``results/bench_ordering/`` (``results/quick/bench_ordering/``).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np
import scipy.sparse as sp

import equitissue as et
from equitissue.io.arguments import positive_int
from equitissue.plasticity import PlasticityParams

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_plasticity import with_pattern_links  # noqa: E402
from common import output_dir  # noqa: E402

NAME = "bench_ordering"
#: Ordering name -> CHOLMOD's method on the particle graph (None: CHOLMOD's own choice on the unknowns).
ORDERINGS = {"cholmod": None, "block-amd": "amd", "block-metis": "metis"}


class BlockOrdering:
    """A permutation of the unknowns, particle by particle, and its action on a fixed sparsity pattern.

    The particle graph (one edge per block of ``K``) is ordered by CHOLMOD's
    ``method``; each particle's unknowns are then numbered consecutively.

    Parameters
    ----------
    K : scipy.sparse.csc_matrix
        Lower triangle of the symmetric matrix (its pattern is read; no duplicate entries).
    owners : ndarray (n,) of int
        The particle of each unknown (each particle's unknowns consecutive in ``K``).
    method : str
        ``"amd"`` or ``"metis"``.

    Attributes
    ----------
    perm : ndarray (n,) of int
        New position ``k`` holds old unknown ``perm[k]``: the reordered matrix is ``K[perm][:, perm]``.
    """

    def __init__(self, K: sp.csc_matrix, owners: np.ndarray, method: str) -> None:
        from sksparse import cholmod

        n = K.shape[0]
        owners = np.asarray(owners, dtype=np.int64)
        cols = np.repeat(np.arange(n), np.diff(K.indptr))
        rows = np.asarray(K.indices, dtype=np.int64)
        first = np.ones(n, dtype=bool)  # each particle's first unknown: their entries are the particle graph
        first[1:] = owners[1:] != owners[:-1]
        edge = first[rows] & first[cols]
        a, b = owners[rows[edge]], owners[cols[edge]]
        m = int(owners.max()) + 1
        diag = np.arange(m)
        G = sp.csc_matrix((np.ones(len(a) + m), (np.concatenate([np.maximum(a, b), diag]),
                                                 np.concatenate([np.minimum(a, b), diag]))), shape=(m, m))
        order = np.asarray(cholmod.analyze(G, mode="simplicial", ordering_method=method).P(), dtype=np.int64)
        rank = np.empty(m, dtype=np.int64)
        rank[order] = diag
        self.perm = np.lexsort((np.arange(n), rank[owners]))
        position = np.empty(n, dtype=np.int64)
        position[self.perm] = np.arange(n)
        r, c = position[rows], position[cols]
        # the reordered lower triangle; entry k of K lands at CSC slot gather^-1[k] (scipy's C conversion sorts)
        slots = sp.coo_matrix((np.arange(1, len(r) + 1, dtype=float), (np.maximum(r, c), np.minimum(r, c))),
                              shape=K.shape).tocsc()
        slots.sort_indices()
        self.gather = slots.data.astype(np.int64) - 1
        self.indices, self.indptr, self.shape = slots.indices, slots.indptr, K.shape

    def matrix(self, K: sp.csc_matrix) -> sp.csc_matrix:
        """The lower triangle of ``K[perm][:, perm]`` (``K`` on the pattern this ordering was made for)."""
        return sp.csc_matrix((K.data[self.gather], self.indices, self.indptr), shape=self.shape)

    def solver(self, solve):
        """``x -> K^-1 x`` from the reordered matrix's ``y -> Kp^-1 y``."""

        def permuted(rhs: np.ndarray) -> np.ndarray:
            x = np.empty_like(rhs)
            x[self.perm] = solve(rhs[self.perm])
            return x

        return permuted


def plastic_matrix(n: int):
    """The lower-triangle Hessian of a fresh ``n``-cell sheet on its plasticity pattern, and each unknown's particle."""
    padded = with_pattern_links(et.random_sheet(n, seed=0), PlasticityParams())
    K, free = et.stiffness_matrix(padded, None, triangle="lower")
    return K, np.flatnonzero(free.ravel()) // free.shape[1]


def _timed(f) -> tuple[float, object]:
    t0 = time.perf_counter()
    out = f()
    return time.perf_counter() - t0, out


def measure_once(K, owners: np.ndarray, name: str, rhs: np.ndarray) -> dict:
    """Analysis, refactorisation and solve of ``K`` under one ordering (ms), and ``nnz(L)``."""
    from sksparse import cholmod  # after equitissue, which loads it with one-thread OpenMP teams

    shift = 1e-8 * float(np.abs(K.diagonal()).mean())
    method = ORDERINGS[name]

    def analyse():
        if method is None:
            return None, K, cholmod.analyze(K, mode="supernodal")
        order = BlockOrdering(K, owners, method)
        A = order.matrix(K)
        return order, A, cholmod.analyze(A, mode="supernodal", ordering_method="natural")

    with et.solvers.threads.limited(1):
        t_analysis, (order, A, factor) = _timed(analyse)
        factor.cholesky_inplace(A, beta=shift)
        times = [_timed(lambda: factor.cholesky_inplace(A, beta=shift))[0] for _ in range(3)]
        solve = factor if order is None else order.solver(factor)
        solves = [_timed(lambda: solve(rhs))[0] for _ in range(5)]
        x = solve(rhs)
        full = K + K.T - _diag(K)
        # backward error: the residual over |A| |x| (A = K + shift I); rounding level for a stable solve
        residual = float(np.abs(full @ x + shift * x - rhs).max() / (abs(full).max() * np.abs(x).max()))
    return dict(nnz_L=int(factor.L().nnz), analysis_ms=1e3 * t_analysis, refactor_ms=1e3 * float(np.median(times)),
                solve_ms=1e3 * float(np.median(solves)), residual=residual)


def _diag(K):
    return sp.diags(K.diagonal())


def measure(n: int, repeat: int) -> list[dict]:
    """Every ordering, alternating, ``repeat`` rounds; one row per ordering."""
    K, owners = plastic_matrix(n)
    rhs = np.random.default_rng(0).standard_normal(K.shape[0])
    runs: dict[str, list[dict]] = {name: [] for name in ORDERINGS}
    load_before = " ".join(f"{x:.2f}" for x in os.getloadavg())
    for _ in range(repeat):
        for name in ORDERINGS:
            runs[name].append(measure_once(K, owners, name, rhs))
    load_after = " ".join(f"{x:.2f}" for x in os.getloadavg())
    base = {k: float(np.median([r[k] for r in runs["cholmod"]])) for k in ("analysis_ms", "refactor_ms", "solve_ms")}
    rows = []
    for name, rs in runs.items():
        row = dict(n=n, unknowns=K.shape[0], ordering=name, nnz_L=rs[-1]["nnz_L"],
                   residual=max(r["residual"] for r in rs), load_before=load_before, load_after=load_after)
        for k in ("analysis_ms", "refactor_ms", "solve_ms"):
            v = np.array([r[k] for r in rs])
            row.update({f"{k}_min": v.min(), f"{k}_median": float(np.median(v)), f"{k}_max": v.max(),
                        f"{k}_ratio": float(np.median(v)) / base[k]})
        rows.append(row)
    return rows


def table(rows: list[dict]) -> str:
    """Markdown table: min-median-max (ms) and the ratio of the medians to CHOLMOD's own ordering."""
    def cell(r, k):
        return f"{r[k + '_min']:.3g}-{r[k + '_median']:.3g}-{r[k + '_max']:.3g} ({r[k + '_ratio']:.2f})"

    out = ["| N | ordering | nnz(L) | analysis ms | refactorisation ms | solve ms | load avg |",
           "|---|---|---|---|---|---|---|"]
    for r in rows:
        out.append(f"| {r['n']} | {r['ordering']} | {r['nnz_L']:,} | {cell(r, 'analysis_ms')} | "
                   f"{cell(r, 'refactor_ms')} | {cell(r, 'solve_ms')} | {r['load_before']} .. {r['load_after']} |")
    return "\n".join(out)


def main(argv: list[str] | None = None) -> list[dict]:
    """Command line (module docstring); prints the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="300 cells, one round")
    parser.add_argument("--repeat", type=positive_int, default=3, help="rounds (default 3)")
    parser.add_argument("--sizes", default="1100,10000,100000", help="comma-separated sheet sizes")
    parser.add_argument("--out", type=Path, default=None, help="output folder")
    args = parser.parse_args(argv)
    sizes = [300] if args.quick else [int(s) for s in args.sizes.split(",")]
    repeat = 1 if args.quick else args.repeat
    rows = [row for n in sizes for row in measure(n, repeat)]
    out = output_dir(NAME, args.quick, args.out)
    et.sweep.to_csv(rows, out / "ordering.csv")
    print(table(rows))
    return rows


if __name__ == "__main__":
    main()
