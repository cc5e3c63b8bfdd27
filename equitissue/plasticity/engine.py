"""The event loop of a plasticity run (paper, section "Plasticity").

One step of :class:`Engine` goes through the event protocol
(:mod:`.protocol`): the rates of every event type of the run (by default
:mod:`.link_events`: removals, eqs ``link_removal``, ``link_removal2``;
insertions, eqs ``link_insert``, ``link_insert2``) are concatenated in the
order of the types, the waiting time is drawn from their total and one
uniform picks the event (:mod:`.events`); the rest lengths advance over the
wait (eq ``linklength``, :func:`.rates.advance_rest_lengths`), the chosen
type's ``apply`` edits a working copy, the tissue is re-equilibrated
(:mod:`.reequilibrate`; a removed link, ``Change.removed_link``, is relaxed
gradually if Newton alone fails), the samples due before the step are
recorded (:mod:`.observers`) and the step is logged (``kind``: the type's
code, :func:`.events.event_codes`). Random draws per step, in this order:
the wait, the choice, the rest-length noise, then whatever ``apply`` draws.

An event that changes the particle set (``Change.parents``) remaps the
loads (:meth:`Loads.remap`), the hardened mask, the recorder's stripes and
held particles, rebuilds the sparsity pattern and Workspace (the kept
factorisation is dropped), and fixes the rigid-motion gauge against the
previous state carried over by the parents map; its re-equilibration has no
continuation tier (the blend needs the old links).

The loop runs steps until the event count or time target, writing
checkpoints (:mod:`.state`) on a schedule, at the end and when a
re-equilibration fails (then :class:`PlasticityError` is raised with the
last good state).

Users call :class:`equitissue.plasticity.Plasticity`; the model and its
defaults are described in :mod:`equitissue.plasticity`, the design in
``docs/design.md``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ..errors import InvalidTissueError
from ..io.progress import progress
from ..solvers import Equilibrium
from ..solvers.gauge import remove_rigid_motion
from ..tissue import Tissue
from .events import EventKind, choose_index, event_codes, waiting_time
from .leap import DEFER_GUARD, Exclusion, catch_up, relaxation_window
from .link_events import LinkInsertion, LinkRemoval, _Cached
from .observers import Observers, Recorder
from .params import PlasticityError
from .protocol import Change, Context, LinkRule
from .rates import advance_rest_lengths
from .reequilibrate import Reequilibrator, sparsity_pattern
from .result import PlasticRun
from .state import Counters, Setup, Snapshot, State, Targets, read_checkpoint, write_checkpoint

__all__ = ["Engine"]


class Engine:
    """The mutable state of one run and its event loop.

    Build one with :meth:`start` (a new run) or :meth:`from_checkpoint`.

    Parameters
    ----------
    setup : Setup
        What stays fixed during the run.
    state : State
        The current equilibrium, time and counts.
    rng : numpy.random.Generator
        The run's PCG64 generator.
    solver : Reequilibrator
        Re-equilibration (Workspace, pattern, run statistics).
    recorder : Recorder
        Samples and event log.
    """

    def __init__(self, setup: Setup, state: State, rng: np.random.Generator, solver: Reequilibrator,
                 recorder: Recorder) -> None:
        self.setup, self.state, self.rng = setup, state, rng
        self.solver, self.recorder = solver, recorder
        self._wall0: float | None = None
        self.events = setup.events
        self.codes, self.event_names = event_codes(self.events)

    # ------------------------------------------------------------ creation
    @classmethod
    def start(cls, setup: Setup, tissue: Tissue, observe: Observers) -> Engine:
        """A new run from ``tissue``, equilibrated first under ``setup.loads``.

        Parameters
        ----------
        setup : Setup
            From :meth:`Setup.prepare`.
        tissue : Tissue
            The prepared initial state (:meth:`Setup.prepare`).
        observe : Observers
            What to record.

        Returns
        -------
        Engine
            At time 0, in the initial equilibrium.

        Raises
        ------
        PlasticityError
            The initial state has no equilibrium under the loads.
        """
        solver = Reequilibrator(setup.params, setup.loads, sparsity_pattern(tissue, setup.params), Counters())
        eq = solver.solve(tissue)
        if eq is None or not eq.converged:
            why = "no equilibrium" if eq is None else eq.message
            raise PlasticityError(f"the initial state has no equilibrium under the loads: {why}", 0.0, 0, None,
                                  None)
        solver.counters.phases.clear()  # phases per step: the initial equilibrium is not a step
        state = State(eq.tissue, eq.reactions, float(eq.energy))
        rng = np.random.Generator(np.random.PCG64(setup.seed))
        return cls(setup, state, rng, solver, Recorder(observe, eq.tissue, setup.loads))

    @classmethod
    def from_checkpoint(cls, path: str | Path, link_rule: LinkRule | None = None,
                        loads: Callable | None = None, callbacks: dict | None = None) -> tuple[Engine, Targets]:
        """The run stored in the checkpoint ``path``, ready to continue bit for bit.

        Parameters
        ----------
        path : path
            Checkpoint file (format 1, 2 or 3, :mod:`.state`).
        link_rule : LinkRule, optional
            The run's link rule if it was not the default (not stored in checkpoints).
        loads : callable, optional
            The run's loads function, if its loads were one (not stored in checkpoints).
        callbacks : dict of str to callable, optional
            The run's observer callbacks (not stored in checkpoints).

        Returns
        -------
        engine : Engine
            The run at the checkpoint.
        targets : Targets
            The stop targets and checkpoint schedule stored with it.

        Raises
        ------
        CheckpointError
            Missing, truncated or corrupt file.
        ValueError
            An unsupported checkpoint format (named in the message), an
            unregistered event type, or a custom link rule not given.
        """
        snap = read_checkpoint(path, link_rule, loads, callbacks)
        solver = Reequilibrator(snap.setup.params, snap.setup.loads, snap.pattern, snap.counters)
        solver.workspace.memory.restore(snap.memory)
        return cls(snap.setup, snap.state, snap.rng, solver, snap.recorder), snap.targets

    # ------------------------------------------------------------ state I/O
    def checkpoint(self, path: str | Path, targets: Targets) -> Path:
        """Write the run's current state to the checkpoint ``path``.

        Parameters
        ----------
        path : path
            Checkpoint file.
        targets : Targets
            Stored for :meth:`Plasticity.resume`.

        Returns
        -------
        pathlib.Path
            ``path``.
        """
        snap = Snapshot(self.setup, self.state, self.rng, self.counters_now(), self.solver.pattern,
                        self.solver.workspace.memory.state(), self.recorder, targets)
        return write_checkpoint(path, snap)

    def counters_now(self) -> Counters:
        """The run statistics including the current Workspace and loop.

        Returns
        -------
        Counters
            A copy: symbolic analyses of the current Workspace and the wall
            time of the current loop added.
        """
        c = self.solver.counters.copy()
        c.symbolic_analyses += self.solver.analyses
        c.wall_before += time.perf_counter() - self._wall0 if self._wall0 is not None else 0.0
        return c

    def result(self, reason: str) -> PlasticRun:
        """Everything recorded so far, as a :class:`PlasticRun`.

        Parameters
        ----------
        reason : str
            Why the run stopped (``PlasticRun.reason``).

        Returns
        -------
        PlasticRun
            With a copy of the current tissue.
        """
        s = self.state
        stats = self.counters_now().stats(s.n_events, s.n_steps, len(self.solver.pattern))
        return PlasticRun(tissue=s.tissue.copy(), loads=self.setup.loads, time=s.time, n_events=s.n_events,
                          n_steps=s.n_steps, reason=reason, samples=self.recorder.sample_arrays(),
                          events=self.recorder.event_arrays(), params=self.setup.params,
                          observers=self.recorder.config, seed=self.setup.seed, stats=stats,
                          event_names=dict(self.event_names))

    # ------------------------------------------------------------ one step
    def context(self) -> Context:
        """What the event types see in the current state (:class:`.protocol.Context`).

        Returns
        -------
        Context
            The current equilibrium, reactions, time, loads, parameters, link rule and
            hardened mask.
        """
        s, setup = self.state, self.setup
        return Context(s.tissue, s.reactions, s.time, setup.loads, setup.params, setup.link_rule, setup.hardened)

    def step(self, targets: Targets, path: str | Path | None) -> bool:
        """One Gillespie step (module docstring).

        Parameters
        ----------
        targets : Targets
            ``until`` cuts the last wait; stored in a failure checkpoint.
        path : path or None
            Checkpoint written if the re-equilibration fails.

        Returns
        -------
        bool
            False when the run is over: the final advance to ``until`` was
            made, or no event can happen (total rate 0 and no ``until``: the
            run would otherwise wait for ever, capped wait after capped wait).

        Raises
        ------
        PlasticityError
            The re-equilibration failed (the last good state is checkpointed).
        ValueError
            An event type returned invalid rates or an invalid :class:`Change`
            (the message names the type).
        """
        t_start = time.perf_counter()
        measured = self._measured()
        ctx = self.context()
        parts = self._rates(ctx)
        if targets.leap is not None:
            return self._leap_step(targets, path, ctx, parts, (t_start, measured))
        return self._gillespie(targets, path, ctx, parts, (t_start, measured))

    def _gillespie(self, targets: Targets, path: str | Path | None, ctx: Context, parts: list[np.ndarray],
                   clock: tuple[float, float], forced: tuple[float, EventKind | None] | None = None,
                   due: bool = False) -> bool:
        """The exact step of :meth:`step` from the rates ``parts`` of ``ctx`` (``clock``: its start, phases).

        ``forced``: the step's time and kind were drawn by a leap window (:meth:`_window`), which
        was cut there: ``(t, kind)`` with kind ``FINAL_ADVANCE``, ``LOAD_CHANGE``, ``CAPPED_WAIT``, or
        None for an event, which ``due`` restricts to the types other than the link events (chosen
        by their rates in ``ctx``).
        """
        p, rng, now = self.setup.params, self.rng, self.state
        t_start, measured = clock
        saved = rng.bit_generator.state
        if due:
            parts = _only(self.events, parts, links=False)
        every = parts[0] if len(parts) == 1 else np.concatenate([np.zeros(0), *parts])
        total = float(every.sum())
        schedule = self.setup.schedule
        if forced is not None:
            change_at, (t_forced, kind) = forced[0], forced
            wait = t_forced - now.time
            if kind is None and total == 0.0:  # the window's re-equilibration left no rate to the due types
                return True
        else:
            change_at = None if schedule is None else schedule.next_change(now.time)
            if total == 0.0 and targets.until is None and (change_at is None or not schedule.stored):
                return False  # no event can happen and no time target: capped waits would go on for ever
            wait, kind = waiting_time(total, rng, now.time, targets.until, p.max_wait)
            if change_at is not None and now.time + wait >= change_at and (
                    targets.until is None or change_at < targets.until):
                wait, kind = change_at - now.time, EventKind.LOAD_CHANGE  # a deterministic step, like a capped wait
        if not math.isfinite(wait):
            return False
        work = now.tissue.copy()
        chosen = _locate(choose_index(every, total, rng), parts) if kind is None else None
        work.rest_length = advance_rest_lengths(work.rest_length, wait, p.d0, p.relaxation_rate, p.sigma, rng)
        step = self._apply(ctx, chosen, kind, work)
        t_new = targets.until if kind is EventKind.FINAL_ADVANCE else (
            change_at if kind is EventKind.LOAD_CHANGE else now.time + wait)
        solver, setup = self._solver_for(step, t_new)
        eq, substeps = self._relax(solver, step)
        if eq is None or not eq.converged:
            rng.bit_generator.state = saved
            self._fail(eq, step, targets, path, solver)
        self.recorder.sample_before(t_new, now.tissue, now.reactions, now.potential)
        reference = now.tissue
        if step.change.parents is not None:
            reference = self._change_particles(step.change, solver, setup)
        elif solver is not self.solver:  # new loads
            self._adopt(solver, setup)
        self._commit(eq, reference)
        now.time = t_new
        now.n_steps += 1
        now.n_events += int(step.is_event)
        self._log(step, total, eq, substeps)
        self.solver.counters.add_phase("bookkeeping", time.perf_counter() - t_start - (self._measured() - measured))
        return kind is not EventKind.FINAL_ADVANCE

    def _leap_step(self, targets: Targets, path: str | Path | None, ctx: Context, parts: list[np.ndarray],
                   clock: tuple[float, float]) -> bool:
        """A leap step (:mod:`.leap`): a window of link events, one re-equilibration.

        When the window is cut before its first event, the step at the cut (an event of
        another type, a capped wait, the final advance, a load change) is taken as an
        exact step with the window's draws; when it was cut after its events at such a
        step, that step follows. Falls back to the exact step (the generator rewound)
        when there is no link rate or the window's re-equilibration fails.
        """
        p, rng, now = self.setup.params, self.rng, self.state
        saved = rng.bit_generator.state
        every = parts[0] if len(parts) == 1 else np.concatenate([np.zeros(0), *parts])
        total = float(every.sum())
        chosen, exclusion, cut = self._window(ctx, parts, targets) if total > 0 else ([], None, None)
        if not chosen:
            if cut is not None:  # the window's first draw is the step: an event of another type, a cut wait
                return self._gillespie(targets, path, ctx, parts, clock, forced=cut[:2], due=cut[1] is None)
            rng.bit_generator.state = saved
            return self._gillespie(targets, path, ctx, parts, clock)
        t_new = chosen[-1][0] if cut is None else cut[0]
        work = now.tissue.copy()
        work.rest_length = advance_rest_lengths(work.rest_length, t_new - now.time, p.d0, p.relaxation_rate,
                                                p.sigma, rng)
        changes = self._apply_window(ctx, chosen, work)
        self.solver.ensure_pattern(work)
        eq, substeps = self.solver.relax(now.tissue, work, None, -1)
        if eq is None or not eq.converged:
            rng.bit_generator.state = saved
            return self._gillespie(targets, path, ctx, parts, clock)
        self.recorder.sample_before(t_new, now.tissue, now.reactions, now.potential)
        self._commit(eq, now.tissue)
        if targets.leap_conflicts == "defer":
            now.lag = exclusion.lags(t_new)
        now.time = t_new
        now.n_steps += 1
        now.n_events += len(chosen)
        cost = self.solver.cost
        for k, ((t, i, _), change) in enumerate(zip(chosen, changes, strict=True)):
            last = k == len(chosen) - 1
            self.recorder.log(time=t, kind=self.codes[i], a=change.a, b=change.b, value=change.value,
                              rate_total=total, n_links=eq.tissue.n_links, iterations=cost.iterations if last else 0,
                              substeps=substeps if last else 0, factorizations=cost.factorizations if last else 0,
                              residual=eq.residual, wall=cost.wall if last else 0.0)
        t_start, measured = clock
        self.solver.counters.add_phase("bookkeeping", time.perf_counter() - t_start - (self._measured() - measured))
        if cut is not None and cut[2]:  # the window was cut at a step that follows it now
            ctx = self.context()
            return self._gillespie(targets, path, ctx, self._rates(ctx), (time.perf_counter(), self._measured()),
                                   forced=cut[:2], due=cut[1] is None)
        return True

    def _window(self, ctx: Context, parts: list[np.ndarray], targets: Targets
                ) -> tuple[list[tuple[float, int, int]], Exclusion, tuple | None]:
        """A leap window (:mod:`.leap`): its events ``(time, event type, candidate)`` in time order, its
        exclusion, and where it was cut (None: at its last event).

        The link events are drawn from their own total, the first event of the other types
        (divisions, extrusions...) once from theirs: at frozen rates the two processes are
        independent. A window is cut at a time fixed before its next draw is used: that
        event of another type, the end of the run, a load change, a capped wait or its
        length ``tau``; ``cut = (t, kind, follows)``, ``kind`` None for the event (it happens
        at ``t``, after the window), ``follows`` whether a step comes at ``t`` after the
        window. Otherwise a window ends at its last event: once the budget is full
        (:attr:`Exclusion.full`), or (with ``"end"``) before a conflicting draw. Empty with a
        cut when the cut comes first (that step is then all there is), and without one when
        there is no link rate.
        """
        p, now, rng = self.setup.params, self.state, self.rng
        schedule = self.setup.schedule
        change_at = None if schedule is None else schedule.next_change(now.time)
        tau = relaxation_window(ctx.tissue, p, float(targets.leap))
        exclusion = Exclusion(ctx.tissue, targets.leap_hops, float(targets.leap))
        defer = targets.leap_conflicts == "defer"
        link = _only(self.events, parts, links=True)
        every = link[0] if len(link) == 1 else np.concatenate([np.zeros(0), *link])
        total = float(every.sum())
        others = sum(float(r.sum()) for r in _only(self.events, parts, links=False))
        due = now.time + rng.standard_exponential() / others if others > 0 else math.inf
        chosen = self._caught_up(ctx, parts, exclusion) if defer and now.lag is not None else []
        cumulative = np.cumsum(every)
        t, discarded = now.time, 0
        while total > 0 and not exclusion.full:  # the catch-up may have filled the budget
            wait = rng.standard_exponential() / total
            t_next = t + wait
            cut = _cut(t_next, t, due, now.time + tau if chosen else math.inf, targets.until, change_at, p.max_wait)
            if cut is not None:
                return chosen, exclusion, cut
            index = min(int(np.searchsorted(cumulative, rng.random() * total, side="right")), len(every) - 1)
            i, index = _locate(index, parts)
            a, b = self.events[i].particles(ctx, index)
            if defer and chosen and exclusion.conflicts(a, b):
                discarded += 1  # a paused candidate's firing: it catches up in the next window
                if discarded >= DEFER_GUARD:
                    break
                t = t_next
                continue
            if not exclusion.admit(a, b, not chosen, t_next):
                break  # a conflict, with "end"
            chosen.append((t_next, i, index))
            t, discarded = t_next, 0
        return chosen, exclusion, None

    def _caught_up(self, ctx: Context, parts: list[np.ndarray], exclusion: Exclusion) -> list[tuple[float, int, int]]:
        """The firings of the last window's paused candidates, logged now (:mod:`.leap`).

        Admitted in the order of their times, past the budget (the time they make up for is owed);
        one in the neighbourhood of an earlier one pauses again.
        """
        fired = []
        for i, ev in enumerate(self.events):
            if _is_link_event(ev):
                ends = ev.ends(ctx)
                index, early = catch_up(self.state.lag, ends, parts[i], self.rng)
                fired += [(-e, i, int(k), ends[k]) for e, k in zip(early.tolist(), index.tolist(), strict=True)]
        chosen, now = [], self.state.time
        for back, i, index, (a, b) in sorted(fired, key=lambda f: f[:3]):
            if not exclusion.conflicts(a, b):
                exclusion.admit(int(a), int(b), True, now + back)
                chosen.append((now, i, index))
        return chosen

    def _apply_window(self, ctx: Context, chosen: list[tuple[float, int, int]], work: Tissue) -> list[Change]:
        """Apply the window's events to ``work``: removals by decreasing link index, then insertions (appended)."""
        order = sorted(range(len(chosen)), key=lambda k: (not isinstance(self.events[chosen[k][1]], LinkRemoval),
                                                           -chosen[k][2]))
        changes: list[Change | None] = [None] * len(chosen)
        for i in dict.fromkeys(chosen[k][1] for k in order):  # each type's events in one edit, removals first
            ks = [k for k in order if chosen[k][1] == i]
            for k, change in zip(ks, _apply_all(self.events[i], ctx, [chosen[k][2] for k in ks], work, self.rng),
                                 strict=True):
                changes[k] = change
        return changes

    def _measured(self) -> float:
        """Seconds counted so far in the named phases other than ``bookkeeping``."""
        phases = self.solver.counters.phases
        return sum(v for k, v in phases.items() if k != "bookkeeping")

    def _rates(self, ctx: Context) -> list[np.ndarray]:
        """The rates of every event type in ``ctx``, checked, each type's phases timed."""
        counters, out = self.solver.counters, []
        t0 = time.perf_counter()
        for ev in self.events:
            t = time.perf_counter()
            rates = ev.rates(ctx)
            timings = getattr(ev, "last_timings", None)
            if timings:
                for name, seconds in timings.items():
                    counters.add_phase(name, seconds)
            else:
                counters.add_phase("event_rates", time.perf_counter() - t)
            out.append(_checked_rates(ev, rates))
        counters.rates_wall += time.perf_counter() - t0
        return out

    def candidates(self, tissue: Tissue) -> np.ndarray:
        """The insertion candidates of ``tissue`` (:func:`.rates.insertion_candidates`).

        Parameters
        ----------
        tissue : Tissue
            The current equilibrium.

        Returns
        -------
        ndarray (C, 2) of int
            Candidate pairs, rows in lexicographic order (those of the run's
            :class:`.link_events.LinkInsertion`, or of a new one).
        """
        insertion = next((ev for ev in self.events if isinstance(ev, LinkInsertion)), LinkInsertion())
        return insertion.candidates(replace(self.context(), tissue=tissue))

    def _apply(self, ctx: Context, chosen: tuple[int, int] | None, kind: EventKind | None, work: Tissue) -> _Step:
        """Apply the chosen event to ``work`` (or nothing, for a wait)."""
        if chosen is None:
            return _Step(int(kind), kind.label, Change(work), work, False)
        i, index = chosen
        ev = self.events[i]
        before = work.copy()
        change = ev.apply(ctx, index, work, self.rng)
        _check_change(ev, change, before)
        if not isinstance(ev, (LinkRemoval, LinkInsertion)):  # the built-ins edit through the checked Tissue API
            try:
                change.tissue.validate()
            except InvalidTissueError as exc:
                raise ValueError(f"event type {ev.name!r} returned an invalid tissue: {exc}") from None
        if change.removed_link < 0:
            before = change.tissue
        return _Step(self.codes[i], ev.name, change, before, True)

    def _solver_for(self, step: _Step, t_new: float) -> tuple[Reequilibrator, Setup]:
        """The re-equilibrator (and setup) for the step's target: new ones if the particles or loads change."""
        change = step.change
        if step.code == EventKind.LOAD_CHANGE:
            setup = self.setup.scheduled(t_new, change.tissue)
            s = self.solver
            return Reequilibrator(s.params, setup.loads, s.pattern, s.counters), setup
        if change.parents is None:
            if step.is_event:
                self.solver.ensure_pattern(change.tissue)
            return self.solver, self.setup
        setup = self.setup
        loads = setup.loads.remap(change.parents, change.tissue)
        hardened = np.where(change.parents >= 0, setup.hardened[np.maximum(change.parents, 0)], False)
        new = setup.with_particles(loads, hardened, change.parents)
        return self.solver.for_particles(change.tissue, loads), new

    def _adopt(self, solver: Reequilibrator, setup: Setup) -> None:
        """Make ``solver`` and ``setup`` (new loads) the run's; the old Workspace's analyses are counted."""
        self.solver.counters.symbolic_analyses += self.solver.analyses
        self.setup, self.solver = setup, solver
        self.recorder.hold(setup.loads)

    def _relax(self, solver: Reequilibrator, step: _Step) -> tuple[Equilibrium | None, int]:
        """Re-equilibrate the step's target (continuation only where the links of the last state are kept)."""
        change, last = step.change, self.state.tissue
        before = step.before
        if change.parents is not None or not _keeps_links(before, last):
            before = None
        around = tuple(x for x in (change.a, change.b) if x >= 0)
        if self.setup.params.local_hops is not None and step.is_event and around:
            return solver.relax_local(last, change.tissue, before, change.removed_link, around)
        return solver.relax(last, change.tissue, before, change.removed_link)

    def _change_particles(self, change: Change, solver: Reequilibrator, setup: Setup) -> Tissue:
        """Adopt the new particle set (setup, solver, recorder, event types); return the gauge reference."""
        old, parents = self.state.tissue, change.parents
        counters = self.solver.counters
        counters.symbolic_analyses += self.solver.analyses
        counters.pattern_rebuilds += 1
        self.setup, self.solver = setup, solver
        self.recorder.remap(parents, setup.loads)
        for ev in self.events:
            hook = getattr(ev, "on_particles_changed", None)
            if hook is not None:
                hook(parents)
        has = parents >= 0
        at = np.maximum(parents, 0)
        reference = change.tissue.copy()
        reference.positions = np.where(has[:, None], old.positions[at], change.tissue.positions)
        reference.orientations = np.where(has[:, None, None], old.orientations[at], change.tissue.orientations)
        if self.state.lag is not None:  # a daughter carries on its parent's lag, a new particle has none
            self.state.lag = np.where(has, self.state.lag[at], 0.0)
        return reference

    def _commit(self, eq: Equilibrium, reference: Tissue) -> None:
        """Make ``eq`` the current equilibrium (rigid motion of free parts removed, if set).

        The re-equilibration runs ungauged (``equilibrate(gauge=False)``): the
        gauge is fixed here once, relative to ``reference`` (the previous
        equilibrium; after a change of the particle set its state carried over
        by ``Change.parents``, a new particle where it is), also after a
        continuation through intermediate states.
        """
        tissue = eq.tissue
        if self.setup.params.remove_rigid_motion:
            t0 = time.perf_counter()
            tissue = remove_rigid_motion(reference, tissue, self.setup.loads, planar=True if eq.planar else None)
            self.solver.counters.add_phase("gauge", time.perf_counter() - t0)
        self.state.tissue, self.state.reactions, self.state.potential = tissue, eq.reactions, float(eq.energy)

    def _log(self, step: _Step, total: float, eq: Equilibrium, substeps: int) -> None:
        cost, change = self.solver.cost, step.change
        self.recorder.log(time=self.state.time, kind=step.code, a=change.a, b=change.b, value=change.value,
                          rate_total=total, n_links=eq.tissue.n_links, iterations=cost.iterations,
                          substeps=substeps, factorizations=cost.factorizations, residual=eq.residual,
                          wall=cost.wall)

    def _fail(self, eq: Equilibrium | None, step: _Step, targets: Targets, path: str | Path | None,
              solver: Reequilibrator) -> None:
        """Checkpoint and save (``targets.out``) the last good state, then raise :class:`PlasticityError`."""
        why = f"no equilibrium ({solver.failure})" if eq is None else (
            f"Newton did not converge: {eq.reason.name}, {eq.message}")
        saved = self.checkpoint(path, targets) if path is not None else None
        where = f"; last good state checkpointed to {saved}" if saved else ""
        s = self.state
        run = self.result("failed")
        if targets.out is not None:
            run.save(targets.out)
            where += f"; samples, events and the last good state saved in {targets.out}"
        raise PlasticityError(
            f"plasticity stopped at t = {s.time:.6g} s after {s.n_events} events: re-equilibration after "
            f"{step.describe()} failed: {why}{where}", s.time, s.n_events, saved, run)

    # ------------------------------------------------------------ the loop
    def loop(self, targets: Targets, path: str | Path | None, show: bool | None = None) -> PlasticRun:
        """Run steps until a target is reached; checkpoint and save at the end.

        Parameters
        ----------
        targets : Targets
            Stop targets, checkpoint schedule, output directory.
        path : path or None
            Checkpoint file (None: no checkpoints).
        show : bool or None
            False: no progress bar; otherwise as :func:`equitissue.io.progress.progress` decides.

        Returns
        -------
        PlasticRun
            The whole run (also what was recorded before a resume).

        Raises
        ------
        PlasticityError
            A re-equilibration failed.
        """
        self._wall0 = time.perf_counter()
        by_events = targets.events is not None
        with progress(targets.events if by_events else targets.until, "plasticity", quiet=show is False,
                      unit="event" if by_events else "s") as bar:
            bar.update(self._done(by_events))
            reason = self._run_steps(targets, path, bar)
        s = self.state
        self.recorder.sample_before(s.time, s.tissue, s.reactions, s.potential, inclusive=True)
        if path is not None:
            self.checkpoint(path, targets)
        run = self.result(reason)
        if targets.out is not None:
            run.save(targets.out)
        return run

    def _done(self, by_events: bool) -> float:
        """Progress so far: events, or simulated time."""
        return self.state.n_events if by_events else self.state.time

    def _run_steps(self, targets: Targets, path: str | Path | None, bar) -> str:
        """The steps of :meth:`loop`; returns the stop reason."""
        s, by_events = self.state, targets.events is not None
        last_steps, last_wall = s.n_steps, time.perf_counter()
        while True:
            if targets.events is not None and s.n_events >= targets.events:
                return "events"
            if targets.until is not None and s.time >= targets.until:
                return "until"
            before = self._done(by_events)
            if not self.step(targets, path):
                return "until" if targets.until is not None and s.time >= targets.until else "no_events"
            bar.update(self._done(by_events) - before)
            wall = time.perf_counter() - self._wall0
            bar.set_postfix_str(f"{s.n_events} events, t = {s.time:.1f} s, "
                                f"{s.n_steps / max(wall, 1e-9):.1f} steps/s", refresh=False)
            if path is not None and (s.n_steps - last_steps >= targets.checkpoint_every
                                     or time.perf_counter() - last_wall >= targets.checkpoint_seconds):
                self.checkpoint(path, targets)
                last_steps, last_wall = s.n_steps, time.perf_counter()


@dataclass(frozen=True, eq=False)
class _Step:
    """One step: its log code and name, the :class:`Change`, and the target before a link removal."""

    code: int
    label: str
    change: Change
    before: Tissue
    is_event: bool

    def describe(self) -> str:
        """The step in words, for error messages (e.g. ``"link_removal of (3, 7)"``)."""
        if not self.is_event:
            return {EventKind.CAPPED_WAIT: "a capped wait", EventKind.LOAD_CHANGE: "a change of the loads"}.get(
                EventKind(self.code), "the final advance")
        a, b = self.change.a, self.change.b
        return f"{self.label} event" + (f" at particles ({a}, {b})" if a >= 0 or b >= 0 else "")


def _apply_all(ev, ctx: Context, indices: list[int], work: Tissue, rng: np.random.Generator) -> list[Change]:
    """Apply candidates ``indices`` of link event type ``ev`` in order: in one edit
    (``apply_many``) unless a subclass changed what ``apply`` does."""
    if type(ev).apply is _Cached.apply:
        return ev.apply_many(ctx, indices, work, rng)
    return [ev.apply(ctx, j, work, rng) for j in indices]


def _cut(t_next: float, t: float, due: float, end: float, until: float | None, change_at: float | None,
         max_wait: float | None) -> tuple | None:
    """Where a leap window is cut before its draw at ``t_next`` (after its event at ``t``), if anywhere.

    The earliest of: the run's end ``until`` (first on a tie), a load change, the event of another type
    ``due``, the end of the window's length ``end``, and a capped wait ``t + max_wait``; none of them
    before ``t_next``: None.

    Returns
    -------
    tuple or None
        ``(time, kind, follows)`` (:meth:`Engine._window`).
    """
    cuts = [(until, 0, EventKind.FINAL_ADVANCE, True), (change_at, 1, EventKind.LOAD_CHANGE, True),
            (due, 2, None, True), (end, 3, None, False),
            (None if max_wait is None else t + max_wait, 4, EventKind.CAPPED_WAIT, False)]
    hit = [c for c in cuts if c[0] is not None and (c[0] <= t_next if c[1] < 2 else c[0] < t_next)]
    if not hit:
        return None
    when, _, kind, follows = min(hit, key=lambda c: (c[0], c[1]))
    return when, kind, follows


def _is_link_event(ev) -> bool:
    """A built-in link event (removal, insertion): the kind a leap window holds."""
    return isinstance(ev, (LinkRemoval, LinkInsertion))


def _only(events, parts: list[np.ndarray], links: bool) -> list[np.ndarray]:
    """The rates ``parts`` of the link events (``links``) or of the other types; the rest zeroed."""
    return [r if _is_link_event(ev) == links else np.zeros_like(r) for ev, r in zip(events, parts, strict=True)]


def _locate(index: int, parts: list[np.ndarray]) -> tuple[int, int]:
    """(event type, candidate) of ``index`` into the concatenated rates of ``parts``."""
    for i, part in enumerate(parts):
        if index < len(part):
            return i, index
        index -= len(part)
    raise IndexError("event index beyond the concatenated rates")


def _checked_rates(ev, rates) -> np.ndarray:
    """``rates`` as a 1-d float array; ValueError naming the type if not finite and >= 0."""
    r = np.asarray(rates, dtype=float)
    if r.ndim != 1:
        raise ValueError(f"event type {ev.name!r}: rates must be a 1-d array, got shape {r.shape}")
    bad = ~(np.isfinite(r) & (r >= 0))
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ValueError(f"event type {ev.name!r}: rate of candidate {i} is {r[i]} (must be finite and >= 0)")
    return r


def _check_change(ev, change, before: Tissue) -> None:
    """ValueError naming the type unless ``change`` is a :class:`Change` fitting ``before``."""
    if not isinstance(change, Change) or not isinstance(change.tissue, Tissue):
        raise ValueError(f"event type {ev.name!r}: apply must return a Change holding a Tissue, "
                         f"got {type(change).__name__}")
    n = change.tissue.n_particles
    if change.parents is None:
        if n != before.n_particles:
            raise ValueError(f"event type {ev.name!r} changed the particle count ({before.n_particles} -> {n}) "
                             "without Change.parents")
    else:
        parents = np.asarray(change.parents)
        if parents.shape != (n,) or not np.issubdtype(parents.dtype, np.integer):
            raise ValueError(f"event type {ev.name!r}: Change.parents must be ({n},) integers, got {parents.shape}")
        bad = (parents < -1) | (parents >= before.n_particles)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise ValueError(f"event type {ev.name!r}: Change.parents[{i}] = {parents[i]} is not a particle "
                             f"of the state before the event (or -1)")
    if not -1 <= change.removed_link < before.n_links:
        raise ValueError(f"event type {ev.name!r}: Change.removed_link {change.removed_link} is not a link "
                         f"of the state before the event")


def _keeps_links(before: Tissue, last: Tissue) -> bool:
    """True if the first links of ``before`` are those of ``last`` (the continuation's blend applies)."""
    n = last.n_links
    return before.n_links >= n and np.array_equal(before.links[:n], last.links)
