"""The ``equitissue`` command line: thin wrappers around the public API.

Exit codes: 0 success, 1 the solver did not converge, or a plastic run
stopped before its target (a rupture, or no event possible; what was
computed is saved and summarised), 2 bad input (unknown scene, negative N,
an ``--out`` that is a file, a missing, corrupt or incomplete checkpoint,
...). Bad input prints one line on stderr, never a traceback. ``--json``
prints one summary line with the keys :data:`ELASTIC_KEYS` or
:data:`PLASTIC_KEYS` (missing values null), also on failure. Runs write to
``--out``, default ``results/<scene>``.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import runpy
import sys
import warnings
from pathlib import Path

import numpy as np

from .io.arguments import non_negative, non_negative_int, positive_finite, positive_int

EXIT_OK, EXIT_NOT_CONVERGED, EXIT_BAD_INPUT = 0, 1, 2
ELASTIC_SCENES = ("uniaxial", "shear", "bending")
PLASTIC_SCENES = ("clamp-and-relax", "creep", "intercalation")

QUIET_HELP = "no progress bars (there are none either when stderr is not a terminal); the summary is still printed"
#: The keys of the ``--json`` summary of an elastic run and of a plastic run (missing values: null).
ELASTIC_KEYS = ("scene", "n", "links", "converged", "reason", "message", "iterations", "residual", "dofs",
                "wall_time", "linear_solver", "max_reaction", "out", "error")
PLASTIC_KEYS = ("scene", "n", "links", "events", "steps", "time_s", "reason", "message", "wall_time",
                "checkpoint", "out", "error", "held_force")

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


def _script_names(prefix: str) -> str:
    """Names of the studies/benchmarks in the source tree, for ``--help`` ("" outside it)."""
    folder = Path(__file__).resolve().parent.parent / "studies"
    names = sorted(p.stem[len(prefix):] if prefix == "bench_" else p.stem for p in folder.glob(f"{prefix}*.py"))
    return f"; one of {', '.join(names)}" if names else ""


def build_parser() -> argparse.ArgumentParser:
    """The ``equitissue`` argument parser (subcommands run, info, study, bench, derive, resume).

    Returns
    -------
    argparse.ArgumentParser
    """
    parser = _Parser(prog="equitissue", description="Cell-resolved tissue mechanics (Czirok & Isai model).")
    parser.add_argument("--quiet", action="store_true", help=QUIET_HELP)
    common = _Parser(add_help=False)  # --quiet is also accepted after the subcommand
    common.add_argument("--quiet", action="store_true", default=argparse.SUPPRESS, help=QUIET_HELP)
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    _add_run(sub, common)
    study = sub.add_parser("study", parents=[common], help="run a paper-figure study from studies/ (source tree)")
    study.add_argument("name", help=f"the study, e.g. fig2_uniaxial{_script_names('fig')}; arguments after -- "
                                    "go to the study (e.g. -- --quick)")
    study.add_argument("args", nargs=argparse.REMAINDER, help="arguments of the study (see its --help)")
    bench = sub.add_parser("bench", parents=[common],
                           help="run a benchmark from studies/ (e.g. newton -> bench_newton.py)")
    bench.add_argument("name", help=f"the benchmark{_script_names('bench_')}")
    bench.add_argument("args", nargs=argparse.REMAINDER, help="arguments of the benchmark (see its --help)")
    derive = sub.add_parser("derive", parents=[common],
                            help="regenerate equitissue/mechanics/kernels/ and derivations/README.md "
                                 "(python -m derivations)")
    derive.add_argument("--check", action="store_true", help="run the proofs and report stale files, write nothing")
    resume = sub.add_parser("resume", parents=[common], help="resume a plasticity run from its checkpoint")
    resume.add_argument("checkpoint", type=Path, help="checkpoint file written by a plastic run "
                                                      "(e.g. results/creep/checkpoint.npz)")
    resume.add_argument("--json", action="store_true", help="print a machine-readable summary (also on failure)")
    info = sub.add_parser("info", parents=[common],
                          help="versions and which linear solvers are available (and why not)")
    info.add_argument("--json", action="store_true", help="print it as JSON")
    return parser


def _add_run(sub, common: argparse.ArgumentParser) -> None:
    """The ``run`` subcommand's options."""
    run = sub.add_parser("run", parents=[common], help="build a sheet, load it, equilibrate, write results",
                         description="Build a random sheet (paper's initial condition), apply a scene, solve. "
                                     "Lengths in cell sizes d0, forces in F0 = k3 d0, time in s (1/B).")
    run.add_argument("scene", help=f"one of {', '.join(ELASTIC_SCENES + PLASTIC_SCENES)} "
                                   "(the last three: plasticity; clamp-and-relax: stretch by --load, clamp the "
                                   "stripes, relax by link events, paper Fig. 5)")
    run.add_argument("--n", type=positive_int, default=400, help="number of particles (cells), default 400")
    run.add_argument("--seed", type=non_negative_int, default=0,
                     help="random seed >= 0 of the sheet (and of plasticity), default 0")
    run.add_argument("--k1", type=non_negative, default=0.01, help="bend stiffness k1, units of k3 d0^2 (0.01)")
    run.add_argument("--k2", type=non_negative, default=0.01, help="twist stiffness k2, units of k3 d0^2 (0.01)")
    run.add_argument("--k3", type=positive_finite, default=1.0, help="stretch stiffness k3 > 0, force/length (1)")
    run.add_argument("--load", type=non_negative, default=1.0,
                     help="total force per side in units of F0 = k3 d0 (uniaxial, shear, clamp-and-relax, creep); "
                          "bending uses load/10 (default 1)")
    run.add_argument("--tol", type=positive_finite, default=1e-10,
                     help="residual tolerance: max |F_i|, |M_i| in F0, F0 d0; absolute (1e-10)")
    run.add_argument("--solver", default="auto", choices=["auto", "cholmod", "amg", "superlu"],
                     help="linear solver for Newton: auto, cholmod, amg or superlu (auto)")
    run.add_argument("--events", type=positive_int, default=None,
                     help="plastic scenes: number of link events (100 unless --until is given)")
    run.add_argument("--until", type=positive_finite, default=None,
                     help="plastic scenes: simulated time to run to, in s (1/B); with --events: whichever first")
    run.add_argument("--checkpoint-every", type=positive_int, default=1000,
                     help="plastic scenes: steps between checkpoints (<out>/checkpoint.npz; also every 300 s of "
                          "wall time and at the end); resume with 'equitissue resume' (1000)")
    run.add_argument("--leap", type=positive_finite, default=None, metavar="EPS",
                     help="plastic scenes: leap mode, several link events per equilibrium, each window's "
                          "predicted relative rate change below EPS (0.2 agrees with exact Gillespie at "
                          "N = 1100, studies/RESULTS.md); default: exact, one event per equilibrium")
    run.add_argument("--leap-hops", type=non_negative_int, default=2, metavar="K",
                     help="plastic scenes with --leap: no two events of a window within K link hops (2)")
    run.add_argument("--leap-conflicts", choices=("defer", "end"), default=None,
                     help="plastic scenes with --leap: at an event within K hops of one of the window, "
                          "'defer' (default) goes on, the event's neighbourhood waiting for the next window "
                          "and catching up the time it lost; 'end' ends the window there")
    run.add_argument("--out", type=Path, default=None, help="output folder (default results/<scene>)")
    run.add_argument("--json", action="store_true", help="print a machine-readable summary (also on failure)")


def _prepare_out(out: Path) -> Path:
    """Create the output folder ``out``; bad input if it is a file or not writable."""
    if out.exists() and not out.is_dir():
        raise BadInput(f"--out {out}: exists and is not a directory")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise BadInput(f"--out {out}: cannot create the folder ({exc.strerror})") from None
    if not os.access(out, os.W_OK | os.X_OK):
        raise BadInput(f"--out {out}: folder is not writable")
    return out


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
    if scene not in ELASTIC_SCENES + PLASTIC_SCENES:
        raise BadInput(f"unknown scene {scene!r}; choose from {', '.join(ELASTIC_SCENES + PLASTIC_SCENES)}")
    if args.leap is not None and scene not in PLASTIC_SCENES:
        raise BadInput(f"--leap {args.leap}: leap mode is for the plastic scenes ({', '.join(PLASTIC_SCENES)}), "
                       f"not {scene}")
    if args.leap_conflicts is not None and args.leap is None:
        raise BadInput(f"--leap-conflicts {args.leap_conflicts} changes leap mode: give --leap EPS too")
    args.out = _prepare_out(args.out if args.out is not None else Path("results") / scene)
    if scene in PLASTIC_SCENES:
        return _run_plastic(args)
    sheet = et.random_sheet(args.n, seed=args.seed, k1=args.k1, k2=args.k2, k3=args.k3)
    if sheet.n_links == 0:
        raise BadInput(f"--n {args.n}: the sheet has no links; the {scene} scene needs at least 2 particles")
    loads = _scene_loads(scene, sheet, args.load)
    result = et.equilibrate(sheet, loads, tol=args.tol, linear_solver=args.solver)
    io.save(args.out / "equilibrium.npz", result.tissue, loads=loads, result=result,
            params={k: v for k, v in vars(args).items() if k in ("scene", "n", "k1", "k2", "k3", "load", "tol")},
            seed=args.seed)
    _try_exports(args.out, result, loads, sheet, args.scene)
    return _report(args, result, loads, sheet)


def _try_exports(out: Path, result, loads, reference, scene: str) -> None:
    """``equilibrium.vtu`` (ParaView) and ``equilibrium.png``, if meshio / matplotlib are installed."""
    tissue = result.tissue
    try:
        from equitissue import vtk

        vtk.write_vtu(out / "equilibrium.vtu", tissue, loads, reference=reference, reactions=result.reactions)
    except ImportError:
        log.info("meshio not installed: no VTK export")
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        from equitissue.io.plot import plot_run

        title = (f"{scene}: N = {tissue.n_particles}, {'converged' if result.converged else 'NOT converged'}, "
                 f"residual {result.residual:.1e}")
        fig = plot_run(tissue, loads, reference=reference, title=title)
        fig.savefig(out / "equilibrium.png", dpi=110)
        plt.close(fig)
    except ImportError:
        log.info("matplotlib not installed: no PNG")


def _summary(keys: tuple[str, ...], **values) -> dict:
    """The ``--json`` summary: every key of ``keys``, missing values None (null)."""
    return {k: values.get(k) for k in keys}


def _report(args, result, loads, sheet) -> int:
    reactions = np.linalg.norm(result.reactions, axis=1) if loads is not None else np.zeros(0)
    summary = _summary(ELASTIC_KEYS, scene=args.scene, n=sheet.n_particles, links=sheet.n_links,
                       converged=result.converged, reason=result.reason.name, message=result.message,
                       iterations=result.iterations, residual=result.residual, dofs=result.dofs,
                       wall_time=result.wall_time, linear_solver=result.linear_solver,
                       max_reaction=float(reactions.max()) if reactions.any() else None, out=str(args.out))
    if args.json:
        print(json.dumps(summary, default=float))
    else:
        print(f"{args.scene}: N={sheet.n_particles}: {result.summary()}; results in {args.out}")
    return EXIT_OK if result.converged else EXIT_NOT_CONVERGED


def _run_plastic(args) -> int:
    """clamp-and-relax: stretched by ``--load`` (uniaxial), stripes clamped by
    anchor springs, relaxed by link events (paper Fig. 5). creep: constant
    uniaxial load, loaded edges hardened (rotations locked, stronger links;
    paper Fig. 6). intercalation: active intercalation along x (alpha = 1) in
    a free sheet (paper Fig. 7)."""
    import equitissue as et
    from equitissue.plasticity import Plasticity, PlasticityParams

    sheet = et.random_sheet(args.n, seed=args.seed, k1=args.k1, k2=args.k2, k3=args.k3)
    if args.scene in ("creep", "clamp-and-relax") and sheet.n_links == 0:
        raise BadInput(f"--n {args.n}: the sheet has no links; the {args.scene} scene needs at least 2 particles")
    params, hardened = PlasticityParams(), None
    if args.scene == "clamp-and-relax":
        sheet, loads = _clamped(args, sheet)
    elif args.scene == "creep":
        loads = _scene_loads("uniaxial", sheet, args.load)
        hardened = np.flatnonzero(np.any(loads.forces != 0, axis=1))
        loads.lock_rotation(hardened)
    else:
        loads, params = None, PlasticityParams(alpha=1.0)
    events = args.events if args.events is not None or args.until is not None else 100
    return _plastic_outcome(args, lambda: Plasticity(params).run(
        sheet, loads, events=events, until=args.until, seed=args.seed, hardened=hardened,
        checkpoint=_checkpoint_of(args), checkpoint_every=args.checkpoint_every, out=args.out,
        leap=args.leap, leap_hops=args.leap_hops,
        **({} if args.leap_conflicts is None else {"leap_conflicts": args.leap_conflicts})))


def _clamped(args, sheet):
    """The Fig. 5 scene: the sheet stretched by ``--load`` F0 per side (load stepping), then clamped."""
    import equitissue as et

    stretched = et.equilibrate(sheet, _scene_loads("uniaxial", sheet, args.load), tol=args.tol,
                               linear_solver=args.solver)
    if not stretched.converged:
        raise BadInput(f"--load {args.load}: the sheet does not stretch to an equilibrium ({stretched.message})")
    return stretched.tissue, et.scenes.clamp(stretched.tissue)


def _plastic_outcome(args, go) -> int:
    """Run ``go()`` (a plastic run); report it, also when it fails part-way (exit 1, JSON printed)."""
    from equitissue.plasticity import PlasticityError

    try:
        return _report_plastic(args, go())
    except PlasticityError as exc:
        if exc.result is None:  # the initial state has no equilibrium: bad input
            raise
        print(f"error: {exc}", file=sys.stderr)
        _report_plastic(args, exc.result, message=str(exc), error=str(exc))
        return EXIT_NOT_CONVERGED


_PLASTIC_MESSAGES = {"events": "event target reached", "until": "time target reached",
                     "no_events": "no event can happen (total rate 0): the run cannot go on",
                     "failed": "a re-equilibration failed"}


def _checkpoint_of(args) -> Path:
    """The checkpoint of a plastic run: the one resumed, or ``<out>/checkpoint.npz``."""
    given = getattr(args, "checkpoint", None)
    return (given if given is not None else args.out / "checkpoint.npz").absolute()


def _report_plastic(args, run, message: str | None = None, error: str | None = None) -> int:
    """Print the summary of a plastic run; exit 0 if it reached its target, else 1."""
    out = getattr(args, "out", None)
    summary = _summary(PLASTIC_KEYS, scene=getattr(args, "scene", "resume"), n=run.tissue.n_particles,
                       links=run.tissue.n_links, events=run.n_events, steps=run.n_steps, time_s=run.time,
                       reason=run.reason, message=message or _PLASTIC_MESSAGES.get(run.reason),
                       wall_time=run.stats.get("wall_time"), out=str(out) if out is not None else None,
                       checkpoint=str(_checkpoint_of(args)), error=error, held_force=_held_force(run))
    if args.json:
        print(json.dumps(summary, default=float))
    else:
        print(f"{summary['scene']}: {run.n_events} events, simulated {run.time:.1f} s ({run.reason}: "
              f"{_PLASTIC_MESSAGES.get(run.reason, run.reason)}); {run.tissue.n_links} links now; "
              + (f"held force {summary['held_force']:.3f} of the initial; " if summary["held_force"] is not None
                 else "") + f"results in {summary['out']}")
    return EXIT_OK if run.reason in ("events", "until") else EXIT_NOT_CONVERGED


def _held_force(run) -> float | None:
    """Last sampled force on the high clamp / the first (Fig. 5's relaxation), None without anchors."""
    g = run.samples.get("group_force")
    if not run.loads.has_anchors or g is None or len(g) == 0 or g[0, 1, 0] == 0:
        return None
    return float(g[-1, 1, 0] / g[0, 1, 0])


def _own_quiet(extra: list[str]) -> list[str]:
    """``extra`` without a ``--quiet`` before any ``--`` (it is ours: progress bars off)."""
    head = extra[:extra.index("--")] if "--" in extra else extra
    if "--quiet" in head:
        os.environ["EQUITISSUE_QUIET"] = "1"
        extra = [a for a in head if a != "--quiet"] + extra[len(head):]
    return extra


def _cmd_script(folder: str, prefix: str, args) -> int:
    root = _source_tree()
    candidates = [root / folder / f"{args.name}.py", root / folder / f"{prefix}{args.name}.py"]
    script = next((c for c in candidates if c.exists()), None)
    if script is None:
        choices = sorted(p.stem for p in (root / folder).glob(f"{prefix}*.py"))
        raise BadInput(f"no {folder}/{args.name}.py; available: {', '.join(choices)}")
    extra = _own_quiet(list(args.args))
    sys.argv = [str(script), *[a for a in extra if a != "--"]]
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
    if args.checkpoint.is_dir():
        raise BadInput(f"{args.checkpoint}: is a directory; give the checkpoint file in it "
                       "(a run writes <out>/checkpoint.npz)")
    if not args.checkpoint.is_file():
        raise BadInput(f"{args.checkpoint}: no such file")
    from equitissue.plasticity import Plasticity
    from equitissue.plasticity.state import read_targets

    stored = read_targets(args.checkpoint).out  # absolute: the original run's folder, wherever we are
    args.out = Path(stored) if stored is not None else None
    return _plastic_outcome(args, lambda: Plasticity.resume(args.checkpoint))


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
    warnings.formatwarning = _one_line_warning
    args = None
    try:
        args = build_parser().parse_args(argv)
        if args.quiet:  # silences every progress bar, also in studies and benchmarks run from here
            os.environ["EQUITISSUE_QUIET"] = "1"
        handler = {"run": _cmd_run, "info": _cmd_info, "derive": _cmd_derive, "resume": _cmd_resume,
                   "study": lambda a: _cmd_script("studies", "fig", a),
                   "bench": lambda a: _cmd_script("studies", "bench_", a)}[args.command]
        return handler(args)
    except (BadInput, EquitissueError, ValueError) as exc:
        return _bad_input(args, exc)
    except OSError as exc:  # e.g. the output folder became unwritable or the disk is full
        where = f"{exc.filename}: " if exc.filename else ""
        return _bad_input(args, BadInput(f"{where}cannot read or write ({exc.strerror or exc})"))


def _one_line_warning(message, category, filename, lineno, line=None) -> str:
    """Warnings of the command line in one line, without the source line."""
    return f"warning: {message}\n"


def _bad_input(args, exc: Exception) -> int:
    """One line on stderr (and the JSON summary with ``error`` set, under ``--json``); exit 2."""
    message = " ".join(str(exc).split())
    print(f"error: {message}", file=sys.stderr)
    if getattr(args, "json", False) and args.command in ("run", "resume"):
        plastic = args.command == "resume" or args.scene in PLASTIC_SCENES
        out = getattr(args, "out", None)
        print(json.dumps(_summary(PLASTIC_KEYS if plastic else ELASTIC_KEYS, scene=getattr(args, "scene", "resume"),
                                  reason="error", error=message, out=str(out) if out is not None else None)))
    return EXIT_BAD_INPUT


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
