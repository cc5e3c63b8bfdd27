"""The event loop of a plasticity run (paper, section "Plasticity").

One step of :class:`Engine`: compute every rate (:func:`.rates.step_rates`:
removals, eqs ``link_removal``, ``link_removal2``; insertions, eqs
``link_insert``, ``link_insert2``), draw the waiting time and the event
(:mod:`.events`), advance the rest lengths over the wait (eq
``linklength``, :func:`.rates.advance_rest_lengths`), apply the event,
re-equilibrate (:mod:`.reequilibrate`), record the samples due before the
step (:mod:`.observers`) and log the step. The loop runs steps until the
event count or time target, writing checkpoints (:mod:`.state`) on a
schedule, at the end and when a re-equilibration fails (then
:class:`PlasticityError` is raised with the last good state).

Users call :class:`equitissue.plasticity.Plasticity`; the model and its
defaults are described in :mod:`equitissue.plasticity`, the design in
``docs/design.md``.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from ..io.progress import progress
from ..solvers import Equilibrium
from ..solvers.gauge import remove_rigid_motion
from ..tissue import Tissue
from .events import Event, EventKind, choose_event, waiting_time
from .neighbours import PlanarDelaunay
from .observers import Observers, Recorder
from .params import PlasticityError
from .rates import Rates, advance_rest_lengths, insertion_candidates, insertion_rates, removal_rates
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
        self._delaunay: PlanarDelaunay | None = None  # the last step's triangulation (not checkpointed: same edges)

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
    def from_checkpoint(cls, path: str | Path) -> tuple[Engine, Targets]:
        """The run stored in the checkpoint ``path``, ready to continue bit for bit.

        Parameters
        ----------
        path : path
            Checkpoint file (format 1 or 2, :mod:`.state`).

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
            An unsupported checkpoint format (named in the message).
        """
        snap = read_checkpoint(path)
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
                          observers=self.recorder.config, seed=self.setup.seed, stats=stats)

    # ------------------------------------------------------------ one step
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
        """
        p, rng, now = self.setup.params, self.rng, self.state
        t_start = time.perf_counter()
        measured = self._measured()
        saved = rng.bit_generator.state
        rates = self._rates()
        if rates.total == 0.0 and targets.until is None:
            return False  # no event can happen and no time target: capped waits would go on for ever
        wait, kind = waiting_time(rates.total, rng, now.time, targets.until, p.max_wait)
        if not math.isfinite(wait):
            return False
        work = now.tissue.copy()
        event = choose_event(rates, rng) if kind is None else Event(kind)
        work.rest_length = advance_rest_lengths(work.rest_length, wait, p.d0, p.relaxation_rate, p.sigma, rng)
        if event.kind is EventKind.INSERTION:
            self._insert(work, event.a, event.b)
        t_new = targets.until if event.kind is EventKind.FINAL_ADVANCE else now.time + wait
        if p.local_hops is not None and event.kind.is_event:
            eq, substeps = self.solver.relax_local(now.tissue, work, event.removed, (event.a, event.b))
        else:
            eq, substeps = self.solver.relax(now.tissue, work, event.removed)
        if eq is None or not eq.converged:
            rng.bit_generator.state = saved
            self._fail(eq, event, targets, path)
        self.recorder.sample_before(t_new, now.tissue, now.reactions, now.potential)
        self._commit(eq)
        now.time = t_new
        now.n_steps += 1
        now.n_events += int(event.kind.is_event)
        self._log(event, rates.total, eq, substeps)
        self.solver.counters.add_phase("bookkeeping", time.perf_counter() - t_start - (self._measured() - measured))
        return event.kind is not EventKind.FINAL_ADVANCE

    def _measured(self) -> float:
        """Seconds counted so far in the named phases other than ``bookkeeping``."""
        phases = self.solver.counters.phases
        return sum(v for k, v in phases.items() if k != "bookkeeping")

    def _rates(self) -> Rates:
        """Every rate of the current state (:func:`.rates.step_rates`), each part timed."""
        tissue, params, counters = self.state.tissue, self.setup.params, self.solver.counters
        t0 = time.perf_counter()
        removal, force = removal_rates(tissue, params)
        t1 = time.perf_counter()
        candidates = self.candidates(tissue)
        t2 = time.perf_counter()
        insertion, distance = insertion_rates(tissue, candidates, params)
        rates = Rates(tissue.links, removal, force, candidates, insertion, distance)
        t3 = time.perf_counter()
        counters.add_phase("removal_rates", t1 - t0)
        counters.add_phase("candidates", t2 - t1)
        counters.add_phase("insertion_rates", t3 - t2)
        counters.rates_wall += t3 - t0
        return rates

    def candidates(self, tissue: Tissue) -> np.ndarray:
        """The insertion candidates of ``tissue`` (:func:`.rates.insertion_candidates`).

        Parameters
        ----------
        tissue : Tissue
            The current equilibrium.

        Returns
        -------
        ndarray (C, 2) of int
            Candidate pairs, rows in lexicographic order; in the plane from the triangulation
            kept across steps (:class:`.neighbours.PlanarDelaunay`: the same edges as Qhull's).
        """
        params = self.setup.params
        if params.neighbour_dims != 2:
            return insertion_candidates(tissue, params)
        if self._delaunay is None:
            self._delaunay = PlanarDelaunay()
        return insertion_candidates(tissue, params, self._delaunay.edges(tissue.positions))

    def _insert(self, work: Tissue, a: int, b: int) -> None:
        """Add the stress-free link ``(a, b)`` to ``work`` (pattern grown first if needed)."""
        self.solver.ensure_pattern(work, a, b)
        d = work.link_defaults
        work.add_links(np.array([[a, b]]), k1=d["k1"], k2=d["k2"], k3=d["k3"], f_star=self.setup.new_link_f_star(a, b))

    def _commit(self, eq: Equilibrium) -> None:
        """Make ``eq`` the current equilibrium (rigid motion of free parts removed, if set).

        The re-equilibration runs ungauged (``equilibrate(gauge=False)``): the
        gauge is fixed here once, relative to the previous equilibrium, also
        after a continuation through intermediate states.
        """
        tissue = eq.tissue
        if self.setup.params.remove_rigid_motion:
            t0 = time.perf_counter()
            tissue = remove_rigid_motion(self.state.tissue, tissue, self.setup.loads)
            self.solver.counters.add_phase("gauge", time.perf_counter() - t0)
        self.state.tissue, self.state.reactions, self.state.potential = tissue, eq.reactions, float(eq.energy)

    def _log(self, event: Event, total: float, eq: Equilibrium, substeps: int) -> None:
        cost = self.solver.cost
        self.recorder.log(time=self.state.time, kind=int(event.kind), a=event.a, b=event.b, value=event.value,
                          rate_total=total, n_links=eq.tissue.n_links, iterations=cost.iterations,
                          substeps=substeps, factorizations=cost.factorizations, residual=eq.residual,
                          wall=cost.wall)

    def _fail(self, eq: Equilibrium | None, event: Event, targets: Targets, path: str | Path | None) -> None:
        """Checkpoint and save (``targets.out``) the last good state, then raise :class:`PlasticityError`."""
        why = f"no equilibrium ({self.solver.failure})" if eq is None else (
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
            f"{event.describe()} failed: {why}{where}", s.time, s.n_events, saved, run)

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
