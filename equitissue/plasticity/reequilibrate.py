"""Re-equilibration after a plasticity step (paper, section "Plasticity":
the tissue is relaxed after each event).

After a link removal (eqs ``link_removal``, ``link_removal2``), insertion
(eqs ``link_insert``, ``link_insert2``) or a rest-length advance (eq
``linklength``), mechanical equilibrium is found again by
:func:`equitissue.equilibrate`, warm started from the previous one, in
three tiers:

1. Newton directly on the step's target;
2. if it stalls, up to ``ESCAPES`` rounds of a step along a negative
   curvature direction (:func:`equitissue.solvers.stability.negative_curvature_step`)
   and Newton;
3. then continuation (:func:`equitissue.solvers.stepping.follow`, first step
   1/4): the rest lengths of the old links are blended from their old to
   their new values and a removed link's stiffnesses fade out, ``s`` from 0
   (the last equilibrium) to 1 (the target).

Every tier is deterministic, so runs stay reproducible. All solves share one
:class:`~equitissue.Workspace`, whose sparsity pattern holds the links and
all Delaunay pairs closer than ``d_max (1 + pattern_margin)`` (rebuilt only
when an inserted pair is not in it) and which keeps the last factorisation
for chord steps. Design notes: ``docs/design.md``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ..build import delaunay_links
from ..errors import NoEquilibriumError
from ..loads import Loads
from ..mechanics.law import STIFFNESSES
from ..solvers import Equilibrium, Workspace, equilibrate
from ..solvers.stability import negative_curvature_step
from ..solvers.stepping import follow
from ..tissue import Tissue, pair_keys
from .params import PlasticityParams
from .regauge import FreeSheetMemory
from .state import PHASES, Counters

__all__ = ["ESCAPES", "Reequilibrator", "StepCost", "blend", "neighbourhood", "sparsity_pattern"]

#: Negative-curvature steps tried before continuation.
ESCAPES = 6


@dataclass
class StepCost:
    """What the re-equilibration of one step cost (the event log's columns).

    Attributes
    ----------
    iterations : int
        Newton iterations over all solves of the step.
    factorizations : int
        Numeric factorisations.
    wall : float
        Wall time, s (not reproducible).
    """

    iterations: int = 0
    factorizations: int = 0
    wall: float = 0.0


def sparsity_pattern(tissue: Tissue, params: PlasticityParams) -> np.ndarray:
    """Links plus Delaunay pairs closer than ``d_max (1 + pattern_margin)``.

    Parameters
    ----------
    tissue : Tissue
        The current state (positions in cell sizes).
    params : PlasticityParams
        Resolved parameters: ``d_max``, ``pattern_margin``, ``neighbour_dims``.

    Returns
    -------
    ndarray (P, 2) of int64
        Pairs ``i < j``, sorted by :func:`equitissue.tissue.pair_keys`, unique.
    """
    near = delaunay_links(tissue.positions, params.d_max * (1.0 + params.pattern_margin),
                          dims=params.neighbour_dims)
    own = np.sort(tissue.links, axis=1)
    both = np.concatenate([own, near]) if len(own) else near
    keys = np.unique(pair_keys(both, tissue.n_particles))
    n = np.int64(tissue.n_particles)
    return np.column_stack([keys // n, keys % n])


def neighbourhood(tissue: Tissue, around: tuple[int, int], hops: int) -> np.ndarray:
    """Particles within ``hops`` link hops of the particles ``around`` (N,) bool.

    Parameters
    ----------
    tissue : Tissue
        Its links define the hops.
    around : tuple of int
        Starting particles (an event's two ends).
    hops : int
        Link hops, >= 0.

    Returns
    -------
    ndarray (N,) of bool
        True within reach (``around`` included).
    """
    n = tissue.n_particles
    adjacency = tissue.adjacency()
    reach = np.zeros(n, dtype=bool)
    reach[list(around)] = True
    for _ in range(hops):
        reach = reach | (adjacency @ reach.astype(float) > 0)
    return reach


def blend(target: Tissue, old_rest: np.ndarray, removed: int, s: float) -> Tissue:
    """The step's target a fraction ``s`` of the way from the last equilibrium.

    Rest lengths ``ell_old + s (ell_new - ell_old)`` on the links that
    existed before, the removed link's stiffnesses (``k1``, ``k2``, ``k3``)
    scaled by ``1 - s``; the particle state is ``target``'s.

    Parameters
    ----------
    target : Tissue
        The step's target, the removed link still in it (not modified).
    old_rest : ndarray (L_old,)
        Rest lengths at the last equilibrium, cell sizes.
    removed : int
        Index of the link being removed (-1: none).
    s : float
        Path parameter in [0, 1].

    Returns
    -------
    Tissue
        A new tissue.
    """
    t = target.copy()
    n_old = len(old_rest)
    t.rest_length = t.rest_length.copy()
    t.rest_length[:n_old] = old_rest + s * (target.rest_length[:n_old] - old_rest)
    if removed >= 0:
        for name in STIFFNESSES:
            value = getattr(t, name).copy()
            value[removed] *= 1.0 - s
            setattr(t, name, value)
    return t


def _unloaded(loads: Loads) -> bool:
    """True when ``loads`` hold nothing: no force, torque, anchor, constraint or target."""
    return not (loads.has_anchors or loads.is_constrained or loads.has_targets or np.any(loads.forces)
                or np.any(loads.torques))


class Reequilibrator:
    """Equilibrium after each step, on one Workspace, with the run's statistics.

    Parameters
    ----------
    params : PlasticityParams
        Resolved parameters (``tol``, ``max_iter``, ``linear_solver``,
        ``reuse_factor``, ``d_max``, ``pattern_margin``).
    loads : Loads
        The run's loads.
    pattern : ndarray (P, 2) of int
        The Workspace's pattern links (:func:`sparsity_pattern`).
    counters : Counters
        Run statistics, updated in place.

    Attributes
    ----------
    cost : StepCost
        Cost of the current step (reset by :meth:`relax`).
    failure : str
        Why the last solve found no equilibrium.
    """

    def __init__(self, params: PlasticityParams, loads: Loads, pattern: np.ndarray, counters: Counters) -> None:
        self.params, self.loads, self.counters = params, loads, counters
        self.cost = StepCost()
        self.failure = ""
        self._use(pattern)

    def _use(self, pattern: np.ndarray) -> None:
        self.pattern = pattern
        self._keys = pair_keys(pattern, self.loads.n_particles)
        self.workspace = Workspace(pattern_links=pattern, reuse_factor=self.params.reuse_factor,
                                   stale_steps=self.params.stale_steps)
        if _unloaded(self.loads):  # free sheet: the kept factor also across a change of zero-mode pins
            self.workspace.memory = FreeSheetMemory()

    @property
    def analyses(self) -> int:
        """CHOLMOD symbolic analyses of the current Workspace (not yet in :attr:`counters`)."""
        return getattr(self.workspace.solver, "analyses", 0)

    def ensure_pattern(self, tissue: Tissue) -> None:
        """Rebuild the pattern (and Workspace) around ``tissue`` unless it holds all its links.

        Parameters
        ----------
        tissue : Tissue
            The step's target (e.g. with an inserted link); the new pattern is built from it.
        """
        keys = pair_keys(tissue.links, self.loads.n_particles)
        at = np.minimum(np.searchsorted(self._keys, keys), max(len(self._keys) - 1, 0))
        if len(self._keys) and (self._keys[at] == keys).all():
            return
        self.rebuild(tissue)

    def rebuild(self, tissue: Tissue) -> None:
        """A new pattern and Workspace around ``tissue`` (the kept factorisation is dropped).

        Parameters
        ----------
        tissue : Tissue
            The state the pattern is built from (its particles those of :attr:`loads`).
        """
        self.counters.symbolic_analyses += self.analyses
        self._use(sparsity_pattern(tissue, self.params))
        self.counters.pattern_rebuilds += 1

    def for_particles(self, tissue: Tissue, loads: Loads) -> Reequilibrator:
        """A re-equilibrator for a changed particle set (same counters, new pattern and Workspace).

        Parameters
        ----------
        tissue : Tissue
            The state after the change.
        loads : Loads
            The loads remapped to it (:meth:`Loads.remap`).

        Returns
        -------
        Reequilibrator
            Sharing :attr:`counters`; this one is left as it is (the step may still fail: the
            engine counts the rebuild when it commits the step).
        """
        return Reequilibrator(self.params, loads, sparsity_pattern(tissue, self.params), self.counters)

    def solve(self, tissue: Tissue, loads: Loads | None = None) -> Equilibrium | None:
        """Equilibrate ``tissue`` (warm start: its own state); None if no equilibrium exists.

        Parameters
        ----------
        tissue : Tissue
            The state to relax (not modified).
        loads : Loads, optional
            Other loads than the run's for this solve (then on a fresh Workspace, so the run's
            kept pattern and factorisation stay as they are).

        Returns
        -------
        Equilibrium or None
            Newton's result (converged or not); None with :attr:`failure`
            set when :class:`~equitissue.NoEquilibriumError` is raised.
        """
        p = self.params
        t0 = time.perf_counter()
        # gauge: fixed once per committed step (Engine._commit); no stability report per event (it
        # would cost a factorisation each); descent on Pi with the escapes below, as the runs were defined
        try:
            eq = equilibrate(tissue, self.loads if loads is None else loads, tol=p.tol, max_iter=p.max_iter,
                             linear_solver=p.linear_solver,
                             workspace=self.workspace if loads is None else Workspace(reuse_factor=False),
                             validate=False, gauge=False, stability=False, follow_saddles=False)
        except NoEquilibriumError as exc:
            self.failure = str(exc)
            return None
        finally:
            dt = time.perf_counter() - t0
            self.counters.equilibrate_wall += dt
            self.cost.wall += dt
        self._add_phases(eq.timings, dt)
        factorizations = eq.stats.get("factorizations", 0)
        self.counters.newton_iterations += eq.iterations
        self.counters.factorizations += factorizations
        self.counters.stale_steps += eq.stats.get("stale_steps", 0)
        self.cost.iterations += eq.iterations
        self.cost.factorizations += factorizations
        return eq

    def _add_phases(self, timings: dict, wall: float) -> None:
        """Add one solve's phase timings to the run's counters (the untimed rest as ``newton_other``)."""
        counted = 0.0
        for name, seconds in timings.items():
            key = f"newton_{name}"
            if key in PHASES and key != "newton_other":
                self.counters.add_phase(key, seconds)
                counted += seconds
        self.counters.add_phase("newton_other", max(wall - counted, 0.0))

    def relax_local(self, last: Tissue, target: Tissue, before: Tissue | None, removed: int,
                    around: tuple[int, int]) -> tuple[Equilibrium | None, int]:
        """Re-equilibrate only the particles within ``params.local_hops`` link hops of ``around``.

        The others are held where they are (fixed translations and rotations added to the
        run's loads for this solve), as the authors' code relaxes a neighbourhood of each event.
        The reactions returned are those of the run's own loads (its anchor springs, eq
        ``fix1``), not of the temporary holds. Falls back to :meth:`relax` (the whole tissue)
        when the local solve does not converge.

        Parameters
        ----------
        last, target, before, removed :
            As :meth:`relax`.
        around : tuple of int
            The event's two particles (hops counted over the links of ``before``, else
            ``target``).

        Returns
        -------
        eq : Equilibrium or None
            As :meth:`relax`.
        substeps : int
            0 for a converged local solve; else :meth:`relax`'s count.
        """
        self.cost = StepCost()
        held = ~neighbourhood(target if before is None else before, around, self.params.local_hops)
        loads = self.loads.copy().fix(np.flatnonzero(held)).lock_rotation(np.flatnonzero(held))
        eq = self.solve(target, loads)
        if eq is None or not eq.converged:
            cost = self.cost
            result = self.relax(last, target, before, removed)
            self.cost.iterations += cost.iterations
            self.cost.factorizations += cost.factorizations
            self.cost.wall += cost.wall
            return result
        eq.reactions = self.loads.anchor_forces(eq.tissue.positions)
        return eq, 0

    def relax(self, last: Tissue, target: Tissue, before: Tissue | None, removed: int
              ) -> tuple[Equilibrium | None, int]:
        """Re-equilibrate after a step (the three tiers of the module docstring).

        Parameters
        ----------
        last : Tissue
            The last equilibrium.
        target : Tissue
            The step's target: the event applied, rest lengths advanced (not modified).
        before : Tissue or None
            For the continuation: the target with the removed link still in it
            (``removed >= 0``), or the target itself; its first ``last.n_links``
            links must be those of ``last``. None: no continuation (e.g. the
            particle set changed).
        removed : int
            Index in ``before`` of the link the step removed (-1: none).

        Returns
        -------
        eq : Equilibrium or None
            Converged on success; else the last failed solve, or None if no
            equilibrium exists.
        substeps : int
            Negative-curvature rounds or continuation solves (0: direct
            Newton converged).
        """
        self.cost = StepCost()
        eq = self.solve(target)
        if eq is None or eq.converged:
            return eq, 0
        for attempt in range(1, ESCAPES + 1):
            moved = negative_curvature_step(eq.tissue, self.loads)
            if moved is None:
                break
            eq = self.solve(moved)
            if eq is None or eq.converged:
                return eq, attempt
        if before is None:
            return eq, ESCAPES
        return self._continuation(last, before, removed)

    def _continuation(self, last: Tissue, work: Tissue, removed: int) -> tuple[Equilibrium | None, int]:
        """Reach ``work`` through equilibria of :func:`blend` (first step 1/4, 1/256 smallest)."""

        def solve(state: Tissue, s: float) -> Equilibrium | None:
            trial = blend(work, last.rest_length, removed, s)
            trial.positions, trial.orientations = state.positions, state.orientations
            if s == 1.0 and removed >= 0:
                trial.remove_links([removed])
            return self.solve(trial)

        path = follow(solve, last, first=0.25, max_step=0.5, min_step=1.0 / 256)
        return path.result, path.steps
