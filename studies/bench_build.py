"""Benchmark of the initial-condition builders (paper section "Initial condition, connectivity").

Times :func:`equitissue.build.sheet_points` (random sequential addition,
``d_min = 0.8``) and :func:`equitissue.build.delaunay_links` (Voronoi
neighbours closer than ``d_max = 2``) for N = 1e3, 1e4, 1e5 (and 1e6 with
``--big``), and prints the achieved mean link length (paper: ~1.2).

Run: ``.venv/bin/python studies/bench_build.py [--big] [--3d]``.
"""

from __future__ import annotations

import argparse
import time

from equitissue.build import ball_points, delaunay_links, mean_link_length, sheet_points, slab_points
from equitissue.io.arguments import non_negative_int


def bench(name: str, make_points, n: int, seed: int) -> None:
    """Time one point set and its links; print one table row."""
    t0 = time.perf_counter()
    points = make_points(n, seed=seed)
    t1 = time.perf_counter()
    links = delaunay_links(points, d_max=2.0)
    t2 = time.perf_counter()
    print(
        f"{name:6s} {n:>9d} {t1 - t0:9.2f} {t2 - t1:9.2f} {t2 - t0:9.2f} {len(links):>10d} "
        f"{2 * len(links) / n:7.2f} {mean_link_length(points, links):8.4f}",
        flush=True,
    )


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--big", action="store_true", help="also N = 1e6")
    parser.add_argument("--3d", dest="three_d", action="store_true", help="also the slab and ball builders")
    parser.add_argument("--seed", type=non_negative_int, default=0)
    args = parser.parse_args(argv)

    sizes = [1_000, 10_000, 100_000] + ([1_000_000] if args.big else [])
    builders = [("sheet", sheet_points)]
    if args.three_d:
        builders += [("slab", slab_points), ("ball", ball_points)]
    head = ("shape", "N", "points s", "links s", "total s", "links", "degree", "mean d")
    print("{:6s} {:>9s} {:>9s} {:>9s} {:>9s} {:>10s} {:>7s} {:>8s}".format(*head))
    for name, make_points in builders:
        for n in sizes:
            bench(name, make_points, n, args.seed)


if __name__ == "__main__":
    main()
