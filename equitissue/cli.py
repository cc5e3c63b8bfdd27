"""The ``equitissue`` command line: thin wrappers around the public API.

Exit codes: 0 success, 1 the solver did not converge (or a run stopped
early), 2 bad input (unknown scene, negative N, missing or corrupt file, ...).
Bad input prints one line on stderr, never a traceback.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import runpy
import sys
from pathlib import Path

import numpy as np

EXIT_OK, EXIT_NOT_CONVERGED, EXIT_BAD_INPUT = 0, 1, 2
ELASTIC_SCENES = ("uniaxial", "shear", "bending", "clamp-and-relax")
PLASTIC_SCENES = ("creep", "intercalation")

log = logging.getLogger("equitissue")


class BadInput(Exception):
    """A command-line input problem: reported in one line, exit code 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit 2, as for other bad input
        raise BadInput(f"{self.prog}: {message}")


def _source_tree() -> Path:
    root = Path(__file__).resolve().parent.parent
    if not (root / "studies").is_dir():
        raise BadInput("studies, benchmarks and derivations live in the source tree; run from a git checkout")
    return root


def _positive_int(text: str) -> int:
    value = int(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text}")
    return value


def _non_negative(text: str) -> float:
    value = float(text)
    if not np.isfinite(value) or value < 0:
        raise argparse.ArgumentTypeError(f"must be a finite number >= 0, got {text}")
    return value


def build_parser() -> argparse.ArgumentParser:
    """The ``equitissue`` argument parser (subcommands run, info, study, bench, derive, resume).

    Returns
    -------
    argparse.ArgumentParser
    """
    parser = _Parser(prog="equitissue", description="Cell-resolved tissue mechanics (Czirok & Isai model).")
    parser.add_argument("--quiet", action="store_true",
                        help="no progress bars (there are none either when stderr is not a terminal)")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    run = sub.add_parser("run", help="build a sheet, load it, equilibrate, write results",
                         description="Build a random sheet (paper's initial condition), apply a scene, solve.")
    run.add_argument("scene", help=f"one of {', '.join(ELASTIC_SCENES + PLASTIC_SCENES)}")
    run.add_argument("--n", type=_positive_int, default=400, help="number of particles (cells), default 400")
    run.add_argument("--seed", type=int, default=0, help="random seed of the sheet (and of plasticity)")
    run.add_argument("--k1", type=_non_negative, default=0.01, help="bend stiffness k1, units of k3 d0^2 (0.01)")
    run.add_argument("--k2", type=_non_negative, default=0.01, help="twist stiffness k2, units of k3 d0^2 (0.01)")
    run.add_argument("--k3", type=_non_negative, default=1.0, help="stretch stiffness k3, force/length (1)")
    run.add_argument("--load", type=_non_negative, default=1.0,
                     help="total force per side in units of F0 = k3 d0 (uniaxial, shear, clamp-and-relax); "
                          "bending uses load/10 (default 1)")
    run.add_argument("--tol", type=float, default=1e-10, help="residual tolerance, force units (1e-10)")
    run.add_argument("--solver", default="auto", choices=["auto", "cholmod", "amg", "superlu"],
                     help="linear solver for Newton (auto)")
    run.add_argument("--events", type=_positive_int, default=100, help="plastic scenes: number of events (100)")
    run.add_argument("--out", type=Path, default=Path("results/run"), help="output folder (results/run)")
    run.add_argument("--json", action="store_true", help="print a machine-readable summary")

    study = sub.add_parser("study", help="run a paper-figure study from studies/ (source tree)")
    study.add_argument("name", help="e.g. fig2_uniaxial; extra arguments after -- go to the study")
    study.add_argument("args", nargs=argparse.REMAINDER)
    bench = sub.add_parser("bench", help="run a benchmark from studies/ (e.g. newton -> bench_newton.py)")
    bench.add_argument("name")
    bench.add_argument("args", nargs=argparse.REMAINDER)
    derive = sub.add_parser("derive", help="regenerate equitissue/mechanics/kernels/ and derivations/README.md "
                                           "(python -m derivations)")
    derive.add_argument("--check", action="store_true", help="run the proofs and report stale files, write nothing")
    resume = sub.add_parser("resume", help="resume a plasticity run from its checkpoint")
    resume.add_argument("checkpoint", type=Path)
    resume.add_argument("--json", action="store_true")
    info = sub.add_parser("info", help="versions and which linear solvers are available (and why not)")
    info.add_argument("--json", action="store_true")
    return parser


def _scene_loads(scene: str, sheet, load: float):
    import equitissue as et

    F = load * et.force_unit(sheet)
    if scene == "uniaxial":
        return et.scenes.uniaxial(sheet, F)
    if scene == "shear":
        return et.scenes.shear(sheet, F)
    if scene == "bending":
        return et.scenes.plate_bending(sheet, F / 10)
    raise BadInput(f"unknown scene {scene!r}")


def _cmd_run(args) -> int:
    import equitissue as et
    from equitissue import io

    scene = args.scene
    if scene in PLASTIC_SCENES:
        return _run_plastic(args)
    if scene not in ELASTIC_SCENES:
        raise BadInput(f"unknown scene {scene!r}; choose from {', '.join(ELASTIC_SCENES + PLASTIC_SCENES)}")
    sheet = et.random_sheet(args.n, seed=args.seed, k1=args.k1, k2=args.k2, k3=args.k3)
    if scene == "clamp-and-relax":
        stretched = et.equilibrate(sheet, _scene_loads("uniaxial", sheet, args.load), tol=args.tol,
                                   linear_solver=args.solver)
        if not stretched.converged:
            return _report(args, stretched, None, sheet)
        sheet, loads = stretched.tissue, et.scenes.clamp(stretched.tissue)
    else:
        loads = _scene_loads(scene, sheet, args.load)
    result = et.equilibrate(sheet, loads, tol=args.tol, linear_solver=args.solver)
    args.out.mkdir(parents=True, exist_ok=True)
    io.save(args.out / "equilibrium.npz", result.tissue, loads=loads, result=result,
            params={k: v for k, v in vars(args).items() if k in ("scene", "n", "k1", "k2", "k3", "load", "tol")},
            seed=args.seed)
    _try_exports(args.out, result.tissue, loads, sheet)
    return _report(args, result, loads, sheet)


def _try_exports(out: Path, tissue, loads, reference) -> None:
    try:
        from equitissue import vtk

        vtk.write_vtu(out / "equilibrium.vtu", tissue, loads)
    except ImportError:
        log.info("meshio not installed: no VTK export")
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        from equitissue.io.plot import plot_tissue

        fig, ax = plt.subplots(figsize=(6, 6))
        plot_tissue(tissue, ax, loads, reference=reference)
        fig.savefig(out / "equilibrium.png", dpi=110)
        plt.close(fig)
    except ImportError:
        log.info("matplotlib not installed: no PNG")


def _report(args, result, loads, sheet) -> int:
    summary = {"scene": args.scene, "n": sheet.n_particles, "links": sheet.n_links, "converged": result.converged,
               "reason": result.reason.name, "iterations": result.iterations, "residual": result.residual,
               "dofs": result.dofs, "wall_time": result.wall_time, "linear_solver": result.linear_solver,
               "out": str(args.out)}
    if loads is not None and np.abs(result.reactions).any():
        summary["max_reaction"] = float(np.linalg.norm(result.reactions, axis=1).max())
    if args.json:
        print(json.dumps(summary))
    elif not args.quiet:
        print(f"{args.scene}: N={sheet.n_particles}: {result.summary()}; results in {args.out}")
    return EXIT_OK if result.converged else EXIT_NOT_CONVERGED


def _run_plastic(args) -> int:
    """creep: constant uniaxial load, loaded edges hardened (rotations locked,
    stronger links; paper Fig. 6). intercalation: active intercalation along
    x (alpha = 1) in a free sheet (paper Fig. 7)."""
    import equitissue as et
    from equitissue.plasticity import Plasticity, PlasticityParams

    sheet = et.random_sheet(args.n, seed=args.seed, k1=args.k1, k2=args.k2, k3=args.k3)
    if args.scene == "creep":
        loads = _scene_loads("uniaxial", sheet, args.load)
        edges = np.flatnonzero(np.any(loads.forces != 0, axis=1))
        loads.lock_rotation(edges)
        params, hardened = PlasticityParams(), edges
    else:
        loads, params, hardened = None, PlasticityParams(alpha=1.0), None
    args.out.mkdir(parents=True, exist_ok=True)
    run = Plasticity(params).run(sheet, loads, events=args.events, seed=args.seed, hardened=hardened,
                                 checkpoint=args.out / "checkpoint.npz", out=args.out)
    return _report_plastic(args, run)


def _report_plastic(args, run) -> int:
    summary = {"scene": getattr(args, "scene", "resume"), "n": run.tissue.n_particles, "links": run.tissue.n_links,
               "events": run.n_events, "time_s": run.time, "reason": run.reason, "out": str(getattr(args, "out", ""))}
    if args.json:
        print(json.dumps(summary, default=float))
    elif not getattr(args, "quiet", False):
        print(f"{summary['scene']}: {run.n_events} events, simulated {run.time:.1f} s ({run.reason}); "
              f"{run.tissue.n_links} links now; results in {summary['out']}")
    return EXIT_OK


def _cmd_script(folder: str, prefix: str, args) -> int:
    root = _source_tree()
    candidates = [root / folder / f"{args.name}.py", root / folder / f"{prefix}{args.name}.py"]
    script = next((c for c in candidates if c.exists()), None)
    if script is None:
        choices = sorted(p.stem for p in (root / folder).glob(f"{prefix}*.py"))
        raise BadInput(f"no {folder}/{args.name}.py; available: {', '.join(choices)}")
    extra = [a for a in args.args if a != "--"]
    sys.argv = [str(script), *extra]
    runpy.run_path(str(script), run_name="__main__")
    return EXIT_OK


def _cmd_derive(args) -> int:
    root = _source_tree()
    sys.path.insert(0, str(root))
    sys.argv = ["derivations", *(["--check"] if args.check else [])]
    try:
        runpy.run_module("derivations", run_name="__main__")
    except SystemExit as exc:
        return int(exc.code or 0)
    return EXIT_OK


def _cmd_info(args) -> int:
    import scipy

    import equitissue as et
    from equitissue.solvers.linsolve import AUTO_DIRECT_LIMIT, available_solvers

    versions = {"equitissue": et.__version__, "numpy": np.__version__, "scipy": scipy.__version__,
                "python": sys.version.split()[0]}
    for mod in ("sksparse", "pyamg", "sympy", "matplotlib", "meshio", "dask", "tqdm"):
        try:
            versions[mod] = getattr(__import__(mod), "__version__", "installed")
        except ImportError:
            versions[mod] = None
    solvers = {name: ("available" if why is None else f"unavailable: {why}")
               for name, why in available_solvers().items()}
    info = {"versions": versions, "linear_solvers": solvers,
            "auto": f"cholmod up to {AUTO_DIRECT_LIMIT} unknowns, amg beyond (superlu/amg without cholmod)"}
    if args.json:
        print(json.dumps(info))
    else:
        for k, v in versions.items():
            print(f"{k:>12}: {v if v is not None else 'not installed'}")
        for k, v in solvers.items():
            print(f"{'solver ' + k:>12}: {v}")
        print(f"{'auto':>12}: {info['auto']}")
    return EXIT_OK


def _cmd_resume(args) -> int:
    if not args.checkpoint.exists():
        raise BadInput(f"{args.checkpoint}: no such file")
    from equitissue.plasticity import Plasticity

    try:
        run = Plasticity.resume(args.checkpoint)
    except Exception as exc:  # a corrupt or foreign checkpoint is bad input
        if type(exc).__name__ in ("CheckpointError",):
            raise BadInput(str(exc)) from None
        raise
    args.out = args.checkpoint.parent
    return _report_plastic(args, run)


def main(argv: list[str] | None = None) -> int:
    """Run the command line.

    Parameters
    ----------
    argv : list of str, optional
        Arguments after the program name; default ``sys.argv[1:]``.

    Returns
    -------
    int
        Exit code: 0 success, 1 not converged (or a plastic run stopped
        early), 2 bad input.
    """
    from equitissue.errors import EquitissueError

    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    try:
        args = build_parser().parse_args(argv)
        if args.quiet:  # silences every progress bar, also in studies and benchmarks run from here
            os.environ["EQUITISSUE_QUIET"] = "1"
        handler = {"run": _cmd_run, "info": _cmd_info, "derive": _cmd_derive, "resume": _cmd_resume,
                   "study": lambda a: _cmd_script("studies", "fig", a),
                   "bench": lambda a: _cmd_script("studies", "bench_", a)}[args.command]
        return handler(args)
    except BadInput as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except (EquitissueError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
