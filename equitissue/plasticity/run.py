"""Running and resuming plasticity: :class:`Plasticity`.

``Plasticity(params).run(tissue, loads, ...)`` equilibrates the tissue and
runs the Gillespie event loop (:mod:`.engine`: link removal, eqs
``link_removal``, ``link_removal2``; insertion, eqs ``link_insert``,
``link_insert2``; rest lengths, eq ``linklength``) with every BLAS/OpenMP
pool limited to ``blas_threads`` threads (:func:`equitissue.solvers.threads.limited`);
:meth:`Plasticity.resume` continues a run from its checkpoint bit for bit.
The model and defaults: :mod:`equitissue.plasticity`; design notes:
``docs/design.md``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path

from numpy.typing import ArrayLike

from ..errors import require_tissue
from ..io.checkpoint import check_checkpoint_path
from ..loads import Loads
from ..solvers.threads import limited
from ..tissue import Tissue
from .engine import Engine
from .observers import Observers
from .params import PlasticityParams
from .protocol import EventType, LinkRule
from .result import PlasticRun
from .schedule import LoadSchedule
from .state import Setup, Targets

__all__ = ["Plasticity"]


class Plasticity:
    """The plasticity event layer (the model: :mod:`equitissue.plasticity`).

    Parameters
    ----------
    params : PlasticityParams, optional
        Defaults follow the paper's section "Plasticity".
    events : sequence of EventType, optional
        The event types of the run (:mod:`.protocol`), in the order their
        rates are concatenated for the Gillespie draw. None: the built-in
        :class:`~.link_events.LinkRemoval` and
        :class:`~.link_events.LinkInsertion` (constants from ``params``). A
        given list REPLACES them: to add an event type to the paper's rules
        pass ``[*builtin_events(), MyEvent()]``. Register user types
        (:func:`.protocol.register_event`) so checkpoints can restore them.
        Every run works on fresh instances rebuilt by ``from_json(to_json())``
        (so runs share no cached state and a resumed run continues like an
        uninterrupted one): an event type's state must be in its JSON.
    link_rule : LinkRule, optional
        Parameters of new links (default :func:`.protocol.default_link_rule`:
        the tissue's ``link_defaults``). A custom rule is not stored in
        checkpoints: pass it again to :meth:`resume`.

    Raises
    ------
    ValueError
        An event type lacks ``name``, ``rates``, ``apply`` or ``to_json``.
    """

    def __init__(self, params: PlasticityParams | None = None, events: Sequence | None = None,
                 link_rule: LinkRule | None = None) -> None:
        if params is not None and not isinstance(params, PlasticityParams):
            raise TypeError(f"Plasticity: params must be a PlasticityParams (e.g. PlasticityParams(d_max=2.0)), "
                            f"not {type(params).__name__}")
        self.params = PlasticityParams() if params is None else params
        if events is not None:
            events = list(events)
            for i, ev in enumerate(events):
                if not isinstance(ev, EventType):
                    raise ValueError(f"events[{i}] ({type(ev).__name__}) is not an event type: it needs name, "
                                     "rates, apply and to_json (equitissue.plasticity.protocol)")
        self.events = events
        self.link_rule = link_rule

    def run(self, tissue: Tissue, loads: Loads | Sequence | Callable | None = None, *, events: int | None = None,
            until: float | None = None, seed: int = 0, hardened: ArrayLike | None = None,
            observe: Observers | None = None, checkpoint: str | Path | None = None, checkpoint_every: int = 1000,
            checkpoint_seconds: float = 300.0, out: str | Path | None = None,
            blas_threads: int | None = 1, progress: bool | None = None,
            load_interval: float | None = None, leap: float | None = None, leap_hops: int = 2,
            leap_conflicts: str = "defer") -> PlasticRun:
        """Run Gillespie plasticity from ``tissue`` under ``loads``.

        Parameters
        ----------
        tissue : Tissue
            Initial state (not modified). It is equilibrated first.
        loads : Loads, list of (float, Loads), callable, optional
            A Loads: held constant during the run (forces, anchors of eq
            ``fix1``, constraints). A list of ``(time, Loads)`` (first time
            0, increasing): each in force from its time on. A function
            ``f(t) -> Loads``: evaluated every ``load_interval`` seconds (at
            ``t = 0, dt, 2 dt, ...``), piecewise constant in between. A
            change of loads cuts the wait (a deterministic step, logged as
            ``EventKind.LOAD_CHANGE``) and the tissue is re-equilibrated
            under the new loads (:mod:`.schedule`). A list is stored in
            checkpoints, a function must be passed again to :meth:`resume`.
        events, until : int, float
            Stop after this many link events and/or at this time (s); at least one.
        seed : int
            Seed of the PCG64 generator.
        hardened : array_like of int or bool mask, optional
            Particles whose links have ``F*`` multiplied by ``params.hardening``
            (also links inserted later).
        observe : Observers, optional
            What to record (default ``Observers()``).
        checkpoint : path, optional
            Checkpoint file, written every ``checkpoint_every`` steps or
            ``checkpoint_seconds`` of wall time, at the end and on failure.
        checkpoint_every : int, default 1000
            Steps between checkpoints.
        checkpoint_seconds : float, default 300
            Wall-clock seconds between checkpoints.
        out : directory, optional
            Where :meth:`PlasticRun.save` writes the results at the end, and
            the last good state when a re-equilibration fails (stored
            absolute in the checkpoint, so a resume from elsewhere writes here).
        blas_threads : int or None
            Threads of every BLAS/OpenMP pool during the run
            (:func:`equitissue.solvers.threads.limited`; 1: bit-reproducible
            everywhere; None: leave the process setting). Stored in the
            checkpoint and used again on resume.
        load_interval : float, optional
            Evaluation interval of loads given as a function, s.
        progress : bool or None
            False: no progress bar. Otherwise a tqdm bar (events or simulated
            time, events so far, steps per second) when standard error is a
            terminal and ``EQUITISSUE_QUIET`` is unset (:mod:`equitissue.io.progress`).
        leap : float, optional
            Leap mode's ``eps`` in (0, 1] (:mod:`.leap`; None, the default:
            exact Gillespie, one re-equilibration per event). A step then
            draws a window of link events with the rates of its start frozen,
            applies them together and re-equilibrates once. The window is cut
            where the rest-length relaxation (eq ``linklength``, mean drift
            plus one standard deviation of its noise) is predicted to change
            some removal rate by more than ``eps`` relative, and at the first
            event of another type (e.g. division, extrusion), a capped wait,
            a load change or the end of the run, which then happen as exact
            steps. It ends earlier before an event within ``leap_hops`` link
            hops of an event of the window (with ``leap_conflicts="end"``)
            or one that would make those neighbourhoods cover
            more than a fraction ``eps`` of the particles. A window whose
            re-equilibration fails is replaced by an exact step.
            ``PlasticityParams.local_hops`` is not used by leap windows.
            Accuracy against the exact algorithm: ``studies/leap.py``,
            ``studies/RESULTS.md`` (0.2 agrees within the error bars at 1100
            cells, with either conflict rule). Stored in the checkpoint: a
            resume keeps the mode.
        leap_hops : int, default 2
            Exclusion radius of leap mode, link hops (>= 0).
        leap_conflicts : {"defer", "end"}, default "defer"
            What a leap window does at an event within ``leap_hops`` of one
            of its events: ``"defer"`` discards the draw and goes on, pausing
            that neighbourhood until the re-equilibration, after which it
            catches up the time it lost with its fresh rates (:mod:`.leap`);
            ``"end"`` (the default in earlier versions) ends the window there.
            Deferred windows grow as ``N``, ended ones as ``sqrt(N)``: at
            1e4 cells 87 against 22 events per window, about 3 times fewer
            re-equilibrations. Both agree with exact Gillespie at eps 0.2
            (1100 cells, ``studies/RESULTS.md``).

        Returns
        -------
        PlasticRun
            Final state, samples, event log and statistics. ``reason`` is
            ``"no_events"`` when the total rate is 0 and ``until`` is not
            given: no event can happen, so the run ends there.

        Raises
        ------
        PlasticityError
            A re-equilibration failed (incl. no equilibrium, e.g. a ruptured
            loaded sample); the last good state is checkpointed and saved to
            ``out``, and is the error's ``result``. Also if the initial state
            has no equilibrium under ``loads``.
        ValueError
            Neither ``events`` nor ``until`` given, a negative ``events``,
            ``until`` or ``seed``, a non-positive checkpoint schedule, a
            ``leap`` outside (0, 1], a negative ``leap_hops``, an unknown
            ``leap_conflicts``, or
            an event type that inserts links while the link rule finds no
            parameter for them (the default rule names the tissue's missing
            default: pass a ``link_rule``).
        InvalidTissueError, InvalidLoadsError
            Malformed input.
        TypeError
            ``tissue`` is not a Tissue.
        IsADirectoryError
            ``checkpoint`` is a directory (nothing is run).
        """
        require_tissue(tissue, "Plasticity.run")
        if events is None and until is None:
            raise ValueError("give events= and/or until=")
        check_checkpoint_path(checkpoint)
        targets = Targets(events, until, checkpoint_every, checkpoint_seconds, out, leap, leap_hops, leap_conflicts)
        schedule = LoadSchedule.of(loads, load_interval)
        with limited(blas_threads):
            setup, start = Setup.prepare(self.params, tissue, None if schedule else loads, hardened, seed=seed,
                                         blas_threads=blas_threads,
                                         events=None if self.events is None else _fresh(self.events),
                                         link_rule=self.link_rule, schedule=schedule)
            engine = Engine.start(setup, start, observe or Observers())
            return engine.loop(targets, checkpoint, progress)

    @staticmethod
    def resume(checkpoint: str | Path, *, events: int | None = None, until: float | None = None,
               checkpoint_every: int | None = None, checkpoint_seconds: float | None = None,
               out: str | Path | None = None, progress: bool | None = None,
               link_rule: LinkRule | None = None, loads: Callable | None = None,
               callbacks: dict | None = None) -> PlasticRun:
        """Continue a run from its checkpoint, bit-identically.

        The stop targets, checkpoint schedule and ``out`` default to those of
        the original run, whose leap mode (``leap``, ``leap_hops``, ``leap_conflicts`` of
        :meth:`run`) is kept; the checkpoint keeps being written to the same file.
        ``progress`` as in :meth:`run`.

        Parameters
        ----------
        checkpoint : path
            Checkpoint written by :meth:`run` (or an earlier resume).
        events, until : int, float, optional
            New stop targets (link events, time in s); default the original's.
        checkpoint_every, checkpoint_seconds : int, float, optional
            Checkpoint schedule (steps, wall-clock s); default the original's.
        out : directory, optional
            Where the results are saved at the end; default the original's.
        progress : bool or None
            As in :meth:`run`.
        link_rule : LinkRule, optional
            The run's link rule, if it was not the default (a function is not
            stored in checkpoints; without it such a run is refused).
        loads : callable, optional
            The run's loads function, if its loads were one (not stored in
            checkpoints; without it such a run is refused).
        callbacks : dict of str to callable, optional
            The run's observer callbacks ``{name: f}`` (not stored in
            checkpoints; without them such a run is refused).

        Returns
        -------
        PlasticRun
            The whole run (samples and events since the start).

        Raises
        ------
        CheckpointError
            Missing, truncated or corrupt checkpoint.
        ValueError
            The checkpoint has an unsupported format version, names an event
            type that is not registered (import its module first), or the
            run had a custom link rule, loads function or observer callbacks
            and they are not given again.
        PlasticityError
            A re-equilibration failed after resuming.
        """
        engine, stored = Engine.from_checkpoint(checkpoint, link_rule, loads, callbacks)
        given = dict(events=events, until=until, checkpoint_every=checkpoint_every,
                     checkpoint_seconds=checkpoint_seconds, out=out)
        targets = replace(stored, **{k: v for k, v in given.items() if v is not None})
        with limited(engine.setup.blas_threads):
            return engine.loop(targets, checkpoint, progress)


def _fresh(events: list) -> tuple:
    """New instances of ``events`` (through their JSON), so that runs share no cached state."""
    out = []
    for ev in events:
        from_json = getattr(type(ev), "from_json", None)
        out.append(from_json(ev.to_json()) if callable(from_json) else ev)
    return tuple(out)
