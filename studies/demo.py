"""Main job: equilibrate a 1100-particle sheet under uniaxial tension and
write a PNG (links coloured by compression / tension / neutral).

Run: ``make demo`` (or ``.venv/bin/python studies/demo.py [--n N] [--force F/F0]``).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

import equitissue as et  # noqa: E402
from equitissue.io.arguments import non_negative_int, positive_int
from equitissue.io.plot import plot_tissue  # noqa: E402


def main(argv: list[str] | None = None) -> None:
    """Command line: ``--n``, ``--force`` (F/F0), ``--seed``, ``--out`` (PNG path)."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--n", type=positive_int, default=1100, help="number of particles")
    parser.add_argument("--force", type=float, default=1.0, help="total force per side, in F0 = k3 d0")
    parser.add_argument("--seed", type=non_negative_int, default=0)
    parser.add_argument("--out", type=Path, default=Path("results/demo.png"))
    args = parser.parse_args(argv)

    sheet = et.random_sheet(args.n, seed=args.seed, k1=0.01, k2=0.01, k3=1.0)
    loads = et.scenes.uniaxial(sheet, force=args.force * et.force_unit(sheet))
    result = et.equilibrate(sheet, loads, tol=1e-10)
    print(f"N={sheet.n_particles} L={sheet.n_links} uniaxial F={args.force} F0: {result.summary()}"
          f" [{result.linear_solver}, planar={result.planar}]")

    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(7, 7))
    plot_tissue(result.tissue, ax, loads, reference=sheet,
                title=f"uniaxial tension F = {args.force} F0, N = {sheet.n_particles}"
                      f" ({'converged' if result.converged else 'NOT converged'})")
    fig.tight_layout()
    fig.savefig(args.out, dpi=130)
    print(f"wrote {args.out}")
    if not result.converged:
        raise SystemExit(f"equilibrium not reached: {result.message}")


if __name__ == "__main__":
    main()
