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

from dataclasses import replace
from pathlib import Path

from numpy.typing import ArrayLike

from ..loads import Loads
from ..solvers.threads import limited
from ..tissue import Tissue
from .engine import Engine
from .observers import Observers
from .params import PlasticityParams
from .result import PlasticRun
from .state import Setup, Targets

__all__ = ["Plasticity"]


class Plasticity:
    """The plasticity event layer (the model: :mod:`equitissue.plasticity`).

    Parameters
    ----------
    params : PlasticityParams, optional
        Defaults follow the paper's section "Plasticity".
    """

    def __init__(self, params: PlasticityParams | None = None) -> None:
        self.params = PlasticityParams() if params is None else params

    def run(self, tissue: Tissue, loads: Loads | None = None, *, events: int | None = None,
            until: float | None = None, seed: int = 0, hardened: ArrayLike | None = None,
            observe: Observers | None = None, checkpoint: str | Path | None = None, checkpoint_every: int = 1000,
            checkpoint_seconds: float = 300.0, out: str | Path | None = None,
            blas_threads: int | None = 1, progress: bool | None = None) -> PlasticRun:
        """Run Gillespie plasticity from ``tissue`` under ``loads``.

        Parameters
        ----------
        tissue : Tissue
            Initial state (not modified). It is equilibrated first.
        loads : Loads, optional
            Held constant during the run (forces, anchors of eq ``fix1``, constraints).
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
        progress : bool or None
            False: no progress bar. Otherwise a tqdm bar (events or simulated
            time, events so far, steps per second) when standard error is a
            terminal and ``EQUITISSUE_QUIET`` is unset (:mod:`equitissue.io.progress`).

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
            ``until`` or ``seed``, a non-positive checkpoint schedule, or
            the tissue has per-link
            ``k1``, ``k2``, ``k3`` (or ``f_star`` without ``params.f_star``),
            leaving new links without parameters.
        InvalidTissueError, InvalidLoadsError
            Malformed input.
        """
        if events is None and until is None:
            raise ValueError("give events= and/or until=")
        targets = Targets(events, until, checkpoint_every, checkpoint_seconds, out)
        with limited(blas_threads):
            setup, start = Setup.prepare(self.params, tissue, loads, hardened, seed=seed, blas_threads=blas_threads)
            engine = Engine.start(setup, start, observe or Observers())
            return engine.loop(targets, checkpoint, progress)

    @staticmethod
    def resume(checkpoint: str | Path, *, events: int | None = None, until: float | None = None,
               checkpoint_every: int | None = None, checkpoint_seconds: float | None = None,
               out: str | Path | None = None, progress: bool | None = None) -> PlasticRun:
        """Continue a run from its checkpoint, bit-identically.

        The stop targets, checkpoint schedule and ``out`` default to those of
        the original run; the checkpoint keeps being written to the same file.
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

        Returns
        -------
        PlasticRun
            The whole run (samples and events since the start).

        Raises
        ------
        CheckpointError
            Missing, truncated or corrupt checkpoint.
        ValueError
            The checkpoint has an unsupported format version.
        PlasticityError
            A re-equilibration failed after resuming.
        """
        engine, stored = Engine.from_checkpoint(checkpoint)
        given = dict(events=events, until=until, checkpoint_every=checkpoint_every,
                     checkpoint_seconds=checkpoint_seconds, out=out)
        targets = replace(stored, **{k: v for k, v in given.items() if v is not None})
        with limited(engine.setup.blas_threads):
            return engine.loop(targets, checkpoint, progress)
