"""The state of a plasticity run and its checkpoint format.

A run is the fixed :class:`Setup` (resolved parameters, loads, hardened
particles, seed), the moving :class:`State` (the current equilibrium, time
and counts), the random generator, the run statistics (:class:`Counters`),
the solver's sparsity pattern and kept factorisation, and the recorded
samples and events. A :class:`Snapshot` is all of it; :func:`write_checkpoint`
and :func:`read_checkpoint` store it in a verified, atomic checkpoint file
(:mod:`equitissue.io.checkpoint`), from which a run continues bit for bit.

Checkpoint format 3 (``FORMAT``)
--------------------------------
Arrays: the tissue as :meth:`Tissue.to_arrays` writes it (``tissue/<field>``,
``tissue/meta``), the loads as :meth:`Loads.to_arrays` (``loads/<field>``),
the recorder's state (``sample_*``, ``event_*``, ``recorder_reference``:
:meth:`Recorder.state_arrays`), ``pattern`` (the Workspace's pattern links),
``hardened`` (N,) bool, ``reactions`` (N, 3) and the kept factorisation
(``ws_factor_*``: :meth:`FactorMemory.state
<equitissue.solvers.chord.FactorMemory.state>`). Metadata (JSON):
``format``, ``equitissue`` (library version; compared on resume),
``params``, ``observers``, ``rng`` (PCG64 state), ``time``,
``n_events``, ``n_steps``, ``potential``, ``seed``, ``base_f_star``,
``counters``, ``targets`` and ``blas_threads``.

Format 3 adds ``events`` (the run's event types in order, each
``{"name", "data"}``: its registered name and ``to_json()``) and
``link_rule`` (``"default"``, or the qualified name of a custom rule, which
cannot be stored: :meth:`Plasticity.resume` then needs it passed again and
refuses without it), ``schedule`` (None, the change times of a list of
loads, stored as ``schedule<k>/<field>`` arrays, or a function's name and
interval: the function must be passed again) and, once events changed the
particle set, ``origin`` (N,) (the initial particle of each), and after a leap window with
``leap_conflicts="defer"``, ``leap_lag`` (N,) (``State.lag``). Per-particle arrays have the current particle count
(events may add or remove particles). Format 2 is format 3 without them: it
is read with the built-in removal and insertion.

Format 1 (before the shared serialisation) stored the tissue as
``tissue_<field>`` and the loads as ``loads_<field>``, with the tissue's
``normal_rule`` and ``link_defaults`` in the metadata; it is still read (the
arrays are renamed, nothing else differs), so old checkpoints resume bit for
bit. Any other version is refused with a message naming it.

Units: time in s (``1/B = 1 s``), lengths in cell sizes, forces in
``F0 = k3 d0``. Design notes: ``docs/design.md``.
"""

from __future__ import annotations

import json
import math
import warnings
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

from ..errors import InvalidLoadsError, InvalidTissueError
from ..io.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from ..loads import Loads
from ..tissue import Tissue
from .leap import CONFLICTS
from .link_events import builtin_events
from .observers import Observers, Recorder
from .params import PlasticityParams
from .protocol import LinkRule, default_link_rule, event_type
from .schedule import LoadSchedule, require_plastic

__all__ = ["FORMAT", "PHASES", "Counters", "Setup", "Snapshot", "State", "Targets", "read_checkpoint",
           "read_targets", "write_checkpoint"]

#: Checkpoint format written (formats 1 and 2 are still read: their runs had the built-in events).
FORMAT = 3

#: Phases of a step whose wall time :class:`Counters` keeps: the removal rates, the insertion
#: candidates (Delaunay), the insertion rates, the rates of other event types (``event_rates``),
#: the re-equilibration's own phases (``newton_``
#: plus the solver's ``Record`` phases; ``newton_other``: set-up of the solve, its residual check
#: with the paper-form forces and its result), the rigid-motion gauge and the rest of the step
#: (``bookkeeping``: copies, rest-length advance, samples, event log).
PHASES = ("removal_rates", "candidates", "insertion_rates", "event_rates", "newton_setup", "newton_kernels",
          "newton_assembly", "newton_factorization", "newton_solve", "newton_line_search", "newton_projection",
          "newton_stability", "newton_other", "gauge", "bookkeeping")


@dataclass(frozen=True, eq=False)
class Setup:
    """What stays fixed during a run.

    Attributes
    ----------
    params : PlasticityParams
        Resolved parameters (:meth:`PlasticityParams.resolved`).
    loads : Loads
        The loads the run is held under (eq ``fix1`` anchors, constraints, forces).
    hardened : ndarray (N,) of bool
        Particles whose links have ``F*`` multiplied by ``params.hardening``.
    base_f_star : float or None
        ``F*`` of new links before hardening under the default link rule
        (absolute force, model units; None: the tissue has no default, a
        link rule gives it). Informational (recorded in checkpoints).
    seed : int
        Seed of the PCG64 generator.
    blas_threads : int or None
        BLAS/OpenMP threads during the run (None: the process setting).
    events : tuple of EventType
        The run's event types, in the order of the Gillespie draw (default:
        :func:`.link_events.builtin_events`).
    link_rule : LinkRule
        Parameters of new links (:func:`.protocol.default_link_rule`: the
        tissue's ``link_defaults``).
    schedule : LoadSchedule or None
        Loads that change during the run (None: ``loads`` throughout);
        ``loads`` are then those in force now.
    origin : ndarray (N,) of int or None
        The initial particle each particle descends from (-1: none), once the
        particle set has changed (None: the initial particles).
    """

    params: PlasticityParams
    loads: Loads
    hardened: np.ndarray
    base_f_star: float | None
    seed: int
    blas_threads: int | None = 1
    events: tuple = field(default_factory=lambda: tuple(builtin_events()))
    link_rule: LinkRule = default_link_rule
    schedule: LoadSchedule | None = None
    origin: np.ndarray | None = None

    @classmethod
    def prepare(cls, params: PlasticityParams, tissue: Tissue, loads: Loads | None, hardened: ArrayLike | None, *,
                seed: int, blas_threads: int | None, events: tuple | None = None,
                link_rule: LinkRule | None = None, schedule: LoadSchedule | None = None) -> tuple[Setup, Tissue]:
        """Check the inputs of a new run and apply ``params.f_star`` and hardening.

        ``params.f_star`` (if set) becomes the tissue's default ``f_star`` for
        new links and, on a tissue built with one ``f_star`` for every link,
        the ``f_star`` of every link; a tissue built with a per-link
        ``f_star`` array keeps it. Per-link ``k1``, ``k2``, ``k3`` are kept.

        Parameters
        ----------
        params : PlasticityParams
            As given (resolved here against ``tissue``).
        tissue : Tissue
            Initial state (not modified; validated).
        loads : Loads or None
            Loads (None: no loads), checked against ``tissue``.
        hardened : array_like of int or bool mask, or None
            Hardened particles.
        seed : int
            Seed of the generator.
        blas_threads : int or None
            Threads during the run.
        events : tuple of EventType, optional
            The run's event types (default: the built-in removal and insertion).
        link_rule : LinkRule, optional
            Parameters of new links (default :func:`.protocol.default_link_rule`).
        schedule : LoadSchedule, optional
            Loads changing during the run (then ``loads`` is ignored: the
            schedule's loads at time 0 are used).

        Returns
        -------
        setup : Setup
            The run's fixed part.
        tissue : Tissue
            A copy of ``tissue`` with the per-link ``f_star`` of the run.

        Raises
        ------
        ValueError
            A negative or non-integer ``seed``; an event type that inserts links
            (``new_links = True``) while the default link rule finds no default
            for a parameter (the message names it: pass a ``link_rule``).
        InvalidTissueError, InvalidLoadsError
            Malformed input.
        """
        if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
        tissue = tissue.copy()
        tissue.validate()
        if schedule is not None:
            loads = schedule.at(0.0)
        loads = Loads(tissue) if loads is None else loads.copy()
        loads.check(tissue)
        require_plastic(loads)
        if params.local_hops is not None and loads.is_constrained:
            raise ValueError("PlasticityParams.local_hops needs loads without fixed translations or rotations "
                             "(anchors are fine): the reactions of local solves are the anchor forces")
        events = tuple(builtin_events()) if events is None else tuple(events)
        link_rule = default_link_rule if link_rule is None else link_rule
        resolved = params.resolved(tissue)
        mask = _hardened_mask(hardened, tissue.n_particles)
        if params.f_star is not None:
            if tissue.link_defaults.get("f_star") is not None:  # one F* for every link: params.f_star replaces it
                tissue.f_star = np.full(tissue.n_links, float(params.f_star))
            tissue.link_defaults = dict(tissue.link_defaults, f_star=float(params.f_star))
        if any(getattr(ev, "new_links", False) for ev in events):
            link_rule(tissue, np.zeros((0, 2), dtype=np.int64))  # a missing default is named here, not mid-run
        tissue.f_star = tissue.f_star * np.where(mask[tissue.links].any(axis=1), params.hardening, 1.0)
        base_f_star = tissue.link_defaults.get("f_star")
        return cls(resolved, loads, mask, base_f_star, int(seed), blas_threads, events, link_rule, schedule), tissue

    def with_particles(self, loads: Loads, hardened: np.ndarray, parents: np.ndarray) -> Setup:
        """This setup for a changed particle set (loads, hardened mask and lineage remapped).

        Parameters
        ----------
        loads : Loads
            :meth:`Loads.remap` of :attr:`loads`.
        hardened : ndarray (N_new,) of bool
            The hardened mask remapped.
        parents : ndarray (N_new,) of int
            ``Change.parents`` of the event.

        Returns
        -------
        Setup
        """
        origin = np.arange(len(self.hardened)) if self.origin is None else self.origin
        return replace(self, loads=loads, hardened=hardened,
                       origin=np.where(parents >= 0, origin[np.maximum(parents, 0)], -1))

    def scheduled(self, t: float, tissue: Tissue) -> Setup:
        """This setup with the scheduled loads of time ``t`` (carried over to the current particles).

        Parameters
        ----------
        t : float
            Time of the change, s.
        tissue : Tissue
            The current state.

        Returns
        -------
        Setup

        Raises
        ------
        InvalidLoadsError
            The scheduled loads do not fit the run's initial particles.
        """
        loads = self.schedule.at(t)
        if self.origin is not None:
            loads = loads.remap(self.origin, tissue)
        loads.check(tissue)
        return replace(self, loads=loads)


def _hardened_mask(hardened: ArrayLike | None, n: int) -> np.ndarray:
    """(N,) bool mask of the hardened particles (given as indices or a mask; None: none)."""
    mask = np.zeros(n, dtype=bool)
    if hardened is not None:
        h = np.asarray(hardened)
        mask[np.flatnonzero(h) if h.dtype == bool else h.astype(np.int64)] = True
    return mask


@dataclass(eq=False)
class State:
    """The moving part of a run: the current equilibrium, the time and the counts.

    Attributes
    ----------
    tissue : Tissue
        The current equilibrium.
    reactions : ndarray (N, 3)
        Forces the anchors/constraints exert on the particles (eq ``fix1``), in ``F0``.
    potential : float
        ``Pi`` of the equilibrium, in ``F0 d0``.
    time : float
        Simulated time, s.
    n_events, n_steps : int
        Link events, and steps including capped waits and the final advance.
    lag : ndarray (N,) or None
        Leap mode with ``conflicts="defer"``: the time each particle's neighbourhood was paused for in
        the last window and catches up in the next (:mod:`.leap`), s; None before such a window.
    """

    tissue: Tissue
    reactions: np.ndarray
    potential: float
    time: float = 0.0
    n_events: int = 0
    n_steps: int = 0
    lag: np.ndarray | None = None


@dataclass
class Targets:
    """When a run stops and how it is checkpointed (kept in checkpoints for resuming).

    Attributes
    ----------
    events : int or None
        Stop after this many link events.
    until : float or None
        Stop at this time, s.
    checkpoint_every : int
        Steps between checkpoints.
    checkpoint_seconds : float
        Wall-clock seconds between checkpoints.
    out : str or None
        Directory the results are saved to at the end (stored absolute).
    leap : float or None
        Leap mode's ``eps`` (:mod:`.leap`); None: exact Gillespie.
    leap_hops : int
        Leap mode's exclusion radius in link hops (:data:`.leap.DEFAULT_HOPS`).
    leap_conflicts : str
        What a leap window does at a conflict: ``"defer"`` (default) or ``"end"`` (:data:`.leap.CONFLICTS`).

    Raises
    ------
    ValueError
        Negative or non-integer ``events``, a negative or non-finite
        ``until``, a non-positive checkpoint schedule, a ``leap`` not in
        (0, 1], a negative ``leap_hops`` or an unknown ``leap_conflicts``.
    """

    events: int | None
    until: float | None
    checkpoint_every: int = 1000
    checkpoint_seconds: float = 300.0
    out: str | None = None
    leap: float | None = None
    leap_hops: int = 2
    leap_conflicts: str = "defer"

    def __post_init__(self) -> None:
        if self.events is not None and not (isinstance(self.events, (int, np.integer)) and self.events >= 0):
            raise ValueError(f"events must be an integer >= 0, got {self.events}")
        if self.until is not None and not (math.isfinite(self.until) and self.until >= 0):
            raise ValueError(f"until must be a finite time >= 0 (s), got {self.until}")
        if not (isinstance(self.checkpoint_every, (int, np.integer)) and self.checkpoint_every > 0):
            raise ValueError(f"checkpoint_every must be a positive integer, got {self.checkpoint_every}")
        if not self.checkpoint_seconds > 0:
            raise ValueError(f"checkpoint_seconds must be > 0, got {self.checkpoint_seconds}")
        if self.leap is not None and (isinstance(self.leap, bool) or not (isinstance(self.leap, (int, float))
                                                                and 0 < self.leap <= 1)):
            raise ValueError(f"leap must be None or a relative rate change in (0, 1], got {self.leap!r}")
        if isinstance(self.leap_hops, bool) or not (isinstance(self.leap_hops, (int, np.integer))
                                                    and self.leap_hops >= 0):
            raise ValueError(f"leap_hops must be an integer >= 0, got {self.leap_hops!r}")
        if self.leap_conflicts not in CONFLICTS:
            raise ValueError(f"leap_conflicts must be {' or '.join(map(repr, CONFLICTS))}, got {self.leap_conflicts!r}")
        if self.out is not None:  # absolute: a resume from another directory writes where the run did
            self.out = str(Path(self.out).absolute())

    def to_json(self) -> dict:
        """The targets as a JSON-serialisable dict (``Targets(**d)`` rebuilds them).

        Returns
        -------
        dict
            One entry per field.
        """
        return asdict(self)


@dataclass
class Counters:
    """Run statistics accumulated over the whole run (also across resumes).

    Attributes
    ----------
    newton_iterations, factorizations : int
        Newton iterations and numeric factorisations of all re-equilibrations.
    stale_steps : int
        Newton steps by CG preconditioned with the kept factor where too many links had changed
        for a chord step (:meth:`Newton.stale_iteration <equitissue.solvers.newton.Newton.stale_iteration>`:
        the first step of a leap window, instead of a factorisation).
    pattern_rebuilds, symbolic_analyses : int
        Workspace pattern rebuilds and CHOLMOD symbolic analyses.
    equilibrate_wall, rates_wall : float
        Wall time in re-equilibration and in rate computation, s.
    wall_before : float
        Wall time of the run before the current loop started, s.
    phases : dict of str to float
        Wall time per phase of a step, s (:data:`PHASES`; not reproducible).
    """

    newton_iterations: int = 0
    factorizations: int = 0
    stale_steps: int = 0
    pattern_rebuilds: int = 0
    symbolic_analyses: int = 0
    equilibrate_wall: float = 0.0
    rates_wall: float = 0.0
    wall_before: float = 0.0
    phases: dict = field(default_factory=dict)

    def add_phase(self, name: str, seconds: float) -> None:
        """Add ``seconds`` of wall time to the phase ``name`` (one of :data:`PHASES`).

        Parameters
        ----------
        name : str
            The phase.
        seconds : float
            Wall time, s.

        Raises
        ------
        ValueError
            ``name`` is not one of :data:`PHASES`.
        """
        if name not in PHASES:
            raise ValueError(f"unknown phase {name!r}; phases are {PHASES}")
        self.phases[name] = self.phases.get(name, 0.0) + float(seconds)

    def copy(self) -> Counters:
        """An independent copy (the phase dict copied too).

        Returns
        -------
        Counters
        """
        c = Counters(**vars(self))
        c.phases = dict(self.phases)
        return c

    def stats(self, n_events: int, n_steps: int, pattern_links: int) -> dict:
        """The ``stats`` of :class:`~equitissue.plasticity.PlasticRun`.

        Parameters
        ----------
        n_events, n_steps : int
            Link events and steps of the run.
        pattern_links : int
            Pairs in the Workspace's sparsity pattern now.

        Returns
        -------
        dict
            Wall time (s), events per second, Newton iterations,
            factorisations, stale-preconditioned steps and wall times per step, pattern rebuilds,
            symbolic analyses, pattern size.
        """
        steps = max(n_steps, 1)
        wall = self.wall_before
        return dict(wall_time=wall, events_per_second=n_events / wall if wall else float("nan"),
                    newton_iterations_per_step=self.newton_iterations / steps,
                    factorizations_per_step=self.factorizations / steps,
                    stale_steps_per_step=self.stale_steps / steps,
                    equilibrate_wall_per_step=self.equilibrate_wall / steps,
                    rates_wall_per_step=self.rates_wall / steps,
                    pattern_rebuilds=self.pattern_rebuilds, symbolic_analyses=self.symbolic_analyses,
                    pattern_links=pattern_links,
                    phase_wall_per_step={k: v / steps for k, v in self.phases.items()})


@dataclass(eq=False)
class Snapshot:
    """Everything a run continues from (the contents of a checkpoint).

    Attributes
    ----------
    setup : Setup
        The fixed part.
    state : State
        The current equilibrium, time and counts.
    rng : numpy.random.Generator
        The PCG64 generator, in its current state.
    counters : Counters
        Run statistics up to now.
    pattern : ndarray (P, 2) of int
        The Workspace's pattern links.
    memory : dict of ndarray
        The kept factorisation (:meth:`FactorMemory.state
        <equitissue.solvers.chord.FactorMemory.state>`; empty if none).
    recorder : Recorder
        Samples and events recorded so far.
    targets : Targets
        Stop targets and checkpoint schedule.
    """

    setup: Setup
    state: State
    rng: np.random.Generator
    counters: Counters
    pattern: np.ndarray
    memory: dict
    recorder: Recorder
    targets: Targets


def write_checkpoint(path: str | Path, snap: Snapshot) -> Path:
    """Store ``snap`` in the checkpoint file ``path`` (format 3, atomic, verified).

    Parameters
    ----------
    path : path
        Checkpoint file (the previous one is kept as ``<stem>.prev.npz``).
    snap : Snapshot
        The run's state.

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    setup, state = snap.setup, snap.state
    arrays = state.tissue.to_arrays("tissue/")
    arrays.update(setup.loads.to_arrays("loads/"))
    arrays.update(snap.recorder.state_arrays())
    arrays.update(pattern=snap.pattern, hardened=setup.hardened, reactions=state.reactions)
    arrays.update({f"ws_{k}": v for k, v in snap.memory.items()})
    if setup.schedule is not None:
        arrays.update(setup.schedule.to_arrays())
    if setup.origin is not None:
        arrays["origin"] = setup.origin
    if state.lag is not None:
        arrays["leap_lag"] = state.lag
    from .. import __version__

    meta = dict(format=FORMAT, equitissue=__version__, params=setup.params.to_json(),
                observers=snap.recorder.config.to_json(),
                rng=snap.rng.bit_generator.state, time=state.time, n_events=state.n_events,
                n_steps=state.n_steps, potential=state.potential, seed=setup.seed, base_f_star=setup.base_f_star,
                counters=asdict(snap.counters), targets=snap.targets.to_json(), blas_threads=setup.blas_threads,
                events=[{"name": ev.name, "data": ev.to_json()} for ev in setup.events],
                link_rule=_rule_name(setup.link_rule),
                schedule=None if setup.schedule is None else setup.schedule.to_json())
    return save_checkpoint(path, arrays, meta)


def _rule_name(rule: LinkRule) -> str:
    """``"default"`` for :func:`.protocol.default_link_rule`, else the rule's qualified name."""
    if rule is default_link_rule:
        return "default"
    return f"{getattr(rule, '__module__', '?')}.{getattr(rule, '__qualname__', type(rule).__name__)}"


def _events(meta: dict) -> tuple:
    """The event types recorded in ``meta`` (formats 1 and 2: the built-ins)."""
    if "events" not in meta:
        return tuple(builtin_events())
    out = []
    for entry in meta["events"]:
        try:
            cls = event_type(entry["name"])
        except KeyError as exc:
            raise ValueError(f"the checkpoint's event type {entry['name']!r} is unknown: {exc.args[0]}") from None
        out.append(cls.from_json(entry["data"]))
    return tuple(out)


def _link_rule(meta: dict, given: LinkRule | None) -> LinkRule:
    """The run's link rule: the default, or ``given`` (a custom rule is not stored)."""
    stored = meta.get("link_rule", "default")
    if given is not None:
        return given
    if stored != "default":
        raise ValueError(f"the run used the link rule {stored}, which a checkpoint cannot store: "
                         "pass it again (Plasticity.resume(..., link_rule=...))")
    return default_link_rule


def read_checkpoint(path: str | Path, link_rule: LinkRule | None = None, loads: Callable | None = None,
                    callbacks: dict | None = None) -> Snapshot:
    """The snapshot stored by :func:`write_checkpoint` (or a format-1 or 2 checkpoint).

    Parameters
    ----------
    path : path
        Checkpoint file.
    link_rule : LinkRule, optional
        The run's link rule, if it was not the default (a function cannot be
        stored; the checkpoint records its name only).
    loads : callable, optional
        The run's loads function, if its loads were a function of time (not stored).
    callbacks : dict of str to callable, optional
        The run's observer callbacks (not stored; their names are).

    Returns
    -------
    Snapshot
        The run's state, bit for bit as written.

    Raises
    ------
    CheckpointError
        Missing, truncated or corrupt file, a missing field, or contents
        that fail validation (NaN positions, out-of-range links, arrays
        that do not fit the tissue; the message names the field).
    ValueError
        A format other than 1, 2 or 3 (the message names it and the library
        version that wrote it); an event type of the checkpoint that is not
        registered (:func:`.protocol.register_event`); the run had a custom
        link rule, loads given as a function, or observer callbacks, and
        they are not given again.

    Warns
    -----
    UserWarning
        The checkpoint was written by another library version (the run
        continues, without the bit-for-bit guarantee).
    """
    arrays, meta = _read_verified(path)
    events, rule = _events(meta), _link_rule(meta, link_rule)
    stored = meta.get("schedule")
    schedule = None if stored is None else LoadSchedule.restore(stored, arrays, loads)
    try:
        observers = Observers.from_json(meta["observers"], callbacks)
    except KeyError as exc:
        raise CheckpointError(Path(path), f"missing field {exc.args[0]!r}: not a complete checkpoint") from None
    try:
        snap = _snapshot(arrays, meta, events, rule, schedule, observers)
        _check_state(path, snap)
    except (KeyError, TypeError) as exc:  # a field missing, or a field of the wrong kind
        what = f"missing field {exc.args[0]!r}" if isinstance(exc, KeyError) else f"malformed field ({exc})"
        raise CheckpointError(Path(path), f"{what}: not a complete checkpoint of this library") from None
    except (InvalidTissueError, InvalidLoadsError, ValueError) as exc:
        raise CheckpointError(Path(path), f"invalid contents: {exc}") from None
    return snap


def read_targets(path: str | Path) -> Targets:
    """The stop targets and checkpoint schedule stored in the checkpoint ``path``.

    Parameters
    ----------
    path : path
        Checkpoint file.

    Returns
    -------
    Targets
        As stored (``out`` absolute).

    Raises
    ------
    CheckpointError
        Missing, truncated or corrupt file, or no valid targets in it.
    """
    _, meta = load_checkpoint(path)
    try:
        return _targets(meta)
    except (KeyError, TypeError) as exc:
        raise CheckpointError(Path(path), f"missing or malformed field 'targets' ({exc})") from None


def _read_verified(path: str | Path) -> tuple[dict[str, np.ndarray], dict]:
    """The checkpoint's arrays and metadata, format checked (format 1 renamed), version compared."""
    from .. import __version__

    arrays, meta = load_checkpoint(path)
    version = meta.get("format")
    written_by = meta.get("equitissue", "a version before 0.1.0 recorded it")
    if version == 1:
        try:
            arrays = _from_format_1(arrays, meta)
        except KeyError as exc:
            raise CheckpointError(Path(path), f"missing field {exc.args[0]!r} of a format-1 checkpoint") from None
    elif version not in (2, FORMAT):
        raise ValueError(f"{path}: checkpoint format {version!r} (written by equitissue {written_by}); this "
                         f"version of equitissue ({__version__}) reads formats 1, 2 and {FORMAT}")
    if written_by != __version__:
        warnings.warn(f"{path}: written by equitissue {written_by}, resumed by {__version__}: the run continues "
                      "but is not guaranteed to match an uninterrupted run bit for bit", stacklevel=3)
    return arrays, meta


def _snapshot(arrays: dict[str, np.ndarray], meta: dict, events: tuple, link_rule: LinkRule,
              schedule: LoadSchedule | None, observers: Observers) -> Snapshot:
    """Build the snapshot (raises KeyError / TypeError on missing or malformed fields)."""
    tissue = Tissue.from_arrays(arrays, "tissue/")
    tissue.validate()
    if meta["base_f_star"] is not None:  # formats 1, 2 gave new links base_f_star, not the tissue's default
        tissue.link_defaults = dict(tissue.link_defaults, f_star=float(meta["base_f_star"]))
    loads = Loads.from_arrays(tissue, arrays, "loads/")
    loads.check(tissue)
    setup = Setup(PlasticityParams.from_json(meta["params"]), loads, np.asarray(arrays["hardened"], dtype=bool),
                  meta["base_f_star"], meta["seed"], meta["blas_threads"], events, link_rule, schedule,
                  arrays.get("origin"))
    state = State(tissue, arrays["reactions"], meta["potential"], meta["time"], meta["n_events"], meta["n_steps"],
                  arrays.get("leap_lag"))
    rng = np.random.Generator(np.random.PCG64())
    rng.bit_generator.state = meta["rng"]
    memory = {k[3:]: v for k, v in arrays.items() if k.startswith("ws_")}
    recorder = Recorder.from_state(observers, arrays)
    return Snapshot(setup, state, rng, Counters(**meta["counters"]), arrays["pattern"], memory, recorder,
                    _targets(meta))


def _targets(meta: dict) -> Targets:
    """A checkpoint's targets; one written before ``leap_conflicts`` existed ran with ``"end"``."""
    return Targets(**{"leap_conflicts": "end", **meta["targets"]})


def _check_state(path: str | Path, snap: Snapshot) -> None:
    """Raise CheckpointError if the arrays beside the tissue do not fit it (shapes, indices, finiteness)."""
    n, state = snap.state.tissue.n_particles, snap.state
    problems = []
    if snap.setup.hardened.shape != (n,):
        problems.append(f"hardened has shape {snap.setup.hardened.shape}, expected ({n},)")
    if np.shape(state.reactions) != (n, 3) or not np.isfinite(state.reactions).all():
        problems.append(f"reactions must be finite, of shape ({n}, 3)")
    pattern = np.asarray(snap.pattern)
    if pattern.ndim != 2 or pattern.shape[1:] != (2,) or (pattern.size and not (0 <= pattern.min()
                                                                                 and pattern.max() < n)):
        problems.append(f"pattern must be (P, 2) particle indices in [0, {n})")
    if state.lag is not None and (np.shape(state.lag) != (n,) or not (np.isfinite(state.lag).all()
                                                                     and (state.lag >= 0).all())):
        problems.append(f"leap_lag must be finite, >= 0, of shape ({n},)")
    if not all(math.isfinite(x) and x >= 0 for x in (state.time, state.n_events, state.n_steps)):
        problems.append("time, n_events and n_steps must be finite and >= 0")
    if problems:
        raise CheckpointError(Path(path), "invalid contents: " + "; ".join(problems))


def _from_format_1(arrays: dict[str, np.ndarray], meta: dict) -> dict[str, np.ndarray]:
    """Format-1 arrays renamed to format 2 (``tissue_k`` -> ``tissue/k``, ``loads_k`` -> ``loads/k``)."""
    out = {}
    for k, v in arrays.items():
        for old, new in (("tissue_", "tissue/"), ("loads_", "loads/")):
            if k.startswith(old):
                k = new + k[len(old):]
                break
        out[k] = v
    out["tissue/meta"] = np.array(json.dumps({"normal_rule": meta["normal_rule"],
                                              "link_defaults": meta["link_defaults"]}))
    return out

