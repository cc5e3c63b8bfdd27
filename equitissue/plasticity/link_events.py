"""The built-in event types of the Gillespie engine: link removal and insertion.

Both follow the event protocol (:mod:`.protocol`) and read their constants
from the run's :class:`~equitissue.plasticity.PlasticityParams`
(``ctx.params``), so ``Plasticity(params)`` runs exactly the paper's rules:

* :class:`LinkRemoval`: every link is a candidate, at rate
  ``A exp(F_l / F*_l) (1 - alpha (u_l.p)^2)`` (eqs ``link_removal``,
  ``link_removal2``; :func:`.rates.removal_rates`);
* :class:`LinkInsertion`: every unlinked pair of Delaunay neighbours closer
  than ``d_max`` is a candidate, at rate ``B (1 - d/d_max) (1 - alpha +
  alpha (u.p)^2)`` (eqs ``link_insert``, ``link_insert2``); the new link is
  stress free, its ``k1``, ``k2``, ``k3``, ``f_star`` come from the run's
  link rule (``ctx.link_rule``), ``f_star`` times ``params.hardening`` if
  either end is hardened (``ctx.hardened``).

Their log codes are :class:`.events.EventKind` ``REMOVAL`` (0) and
``INSERTION`` (1). Design notes: ``docs/design.md``.
"""

from __future__ import annotations

import time

import numpy as np

from ..tissue import Tissue
from .events import EventKind
from .neighbours import PlanarDelaunay
from .protocol import Change, Context, register_event
from .rates import insertion_candidates, insertion_rates, removal_rates

__all__ = ["LinkInsertion", "LinkRemoval", "builtin_events"]


class _Cached:
    """Keeps what ``rates`` computed for the context it was given, for ``apply``."""

    def __init__(self) -> None:
        self._ctx: Context | None = None
        self._cache: tuple = ()
        #: Wall time of the phases of the last ``rates`` call, s (read by the engine).
        self.last_timings: dict[str, float] = {}

    def _cached(self, ctx: Context) -> tuple:
        if self._ctx is not ctx:
            self.rates(ctx)
        return self._cache

    def apply(self, ctx: Context, index: int, tissue: Tissue, rng: np.random.Generator) -> Change:
        """Perform candidate ``index`` on ``tissue``: ``apply_many`` of that one (no random draws).

        Parameters
        ----------
        ctx : Context
            The state the rates were computed in.
        index : int
            The candidate (index into this type's ``rates(ctx)``).
        tissue : Tissue
            Working copy of the current equilibrium, rest lengths advanced.
        rng : numpy.random.Generator
            The run's generator (draws here follow the step's own draws).

        Returns
        -------
        Change
        """
        return self.apply_many(ctx, [index], tissue, rng)[0]

    def particles(self, ctx: Context, index: int) -> tuple[int, int]:
        """The particles of candidate ``index`` (a row of ``ends``), without applying it.

        Parameters
        ----------
        ctx : Context
            The state the rates were computed in.
        index : int
            The candidate.

        Returns
        -------
        tuple of int
        """
        a, b = self.ends(ctx)[index]
        return int(a), int(b)

    def to_json(self) -> dict:
        """No parameters of its own (they are the run's ``PlasticityParams``).

        Returns
        -------
        dict
            Empty.
        """
        return {}

    @classmethod
    def from_json(cls, data: dict):
        """Inverse of :meth:`to_json`.

        Parameters
        ----------
        data : dict
            Empty.

        Returns
        -------
        A new instance.
        """
        return cls()

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"


@register_event
class LinkRemoval(_Cached):
    """Removal of a link by Bell's rule (eqs ``link_removal``, ``link_removal2``).

    One candidate per link, rate :func:`.rates.removal_rates` with the run's
    ``removal_rate``, ``force_rule``, ``alpha`` and ``polarity``. ``apply``
    removes the link; the engine relaxes the removal gradually if Newton
    alone does not converge (``Change.removed_link``). Logged value: the Bell
    force ``F_l`` (``F0``).
    """

    name = "link_removal"
    code = EventKind.REMOVAL

    def rates(self, ctx: Context) -> np.ndarray:
        """Removal rate of every link, 1/s."""
        t0 = time.perf_counter()
        rates, force = removal_rates(ctx.tissue, ctx.params)
        self._ctx, self._cache = ctx, (force,)
        self.last_timings = {"removal_rates": time.perf_counter() - t0}
        return rates

    def ends(self, ctx: Context) -> np.ndarray:
        """The particles of every candidate: the links' ends.

        Parameters
        ----------
        ctx : Context
            The state the rates were computed in.

        Returns
        -------
        ndarray (L, 2) of int
        """
        return ctx.tissue.links

    def apply_many(self, ctx: Context, indices, tissue: Tissue, rng: np.random.Generator) -> list[Change]:
        """Remove several candidate links in one edit (a leap window's removals, :mod:`.leap`).

        Parameters
        ----------
        ctx : Context
            The state the rates were computed in.
        indices : sequence of int
            Distinct candidates, in decreasing order (as the window applies them); they index
            ``ctx.tissue``'s links, and ``tissue`` holds those links at the same indices.
        tissue : Tissue
            Working copy of the current equilibrium, rest lengths advanced.
        rng : numpy.random.Generator
            The run's generator (unused: no draws).

        Returns
        -------
        list of Change
            One per index, in the given order.
        """
        (force,) = self._cached(ctx)
        idx = np.asarray(indices, dtype=np.int64)
        ends = ctx.tissue.links[idx]
        tissue.remove_links(idx)
        return [Change(tissue, removed_link=int(i), a=int(a), b=int(b), value=float(force[i]))
                for i, (a, b) in zip(idx.tolist(), ends.tolist(), strict=True)]


@register_event
class LinkInsertion(_Cached):
    """Insertion of a stress-free link between Delaunay neighbours (eqs ``link_insert``, ``link_insert2``).

    Candidates :func:`.rates.insertion_candidates` (in the plane from a
    triangulation kept across steps, :class:`.neighbours.PlanarDelaunay`:
    the same edges as Qhull's), rates :func:`.rates.insertion_rates`. The new
    link's parameters come from ``ctx.link_rule``; its ``f_star`` is
    multiplied by ``params.hardening`` if either end is hardened. Logged
    value: the pair distance (cell sizes).
    """

    name = "link_insertion"
    code = EventKind.INSERTION
    #: It adds links (their parameters from the run's link rule, checked at the start).
    new_links = True

    def __init__(self) -> None:
        super().__init__()
        self._delaunay: PlanarDelaunay | None = None  # kept across steps (not checkpointed: same edges)

    def candidates(self, ctx: Context) -> np.ndarray:
        """The insertion candidates of ``ctx.tissue`` (C, 2), rows in lexicographic order.

        Parameters
        ----------
        ctx : Context
            The current state.

        Returns
        -------
        ndarray (C, 2) of int
        """
        tissue, params = ctx.tissue, ctx.params
        if params.neighbour_dims != 2:
            return insertion_candidates(tissue, params)
        if self._delaunay is None:
            self._delaunay = PlanarDelaunay()
        return insertion_candidates(tissue, params, self._delaunay.edges(tissue.positions))

    def on_particles_changed(self, parents: np.ndarray) -> None:
        """The particle set changed: the kept triangulation is triangulated afresh next time.

        Parameters
        ----------
        parents : ndarray (N_new,) of int
            ``Change.parents`` of the event.
        """
        self._delaunay = None

    def rates(self, ctx: Context) -> np.ndarray:
        """Insertion rate of every candidate pair, 1/s."""
        t0 = time.perf_counter()
        pairs = self.candidates(ctx)
        t1 = time.perf_counter()
        rates, distance = insertion_rates(ctx.tissue, pairs, ctx.params)
        self._ctx, self._cache = ctx, (pairs, distance)
        self.last_timings = {"candidates": t1 - t0, "insertion_rates": time.perf_counter() - t1}
        return rates

    def ends(self, ctx: Context) -> np.ndarray:
        """The particles of every candidate: the pairs.

        Parameters
        ----------
        ctx : Context
            The state the rates were computed in.

        Returns
        -------
        ndarray (C, 2) of int
        """
        pairs, _ = self._cached(ctx)
        return pairs

    def apply_many(self, ctx: Context, indices, tissue: Tissue, rng: np.random.Generator) -> list[Change]:
        """Link several candidate pairs in one edit (a leap window's insertions, :mod:`.leap`).

        The link rule is asked once for all pairs; the links are appended in the given order.

        Parameters
        ----------
        ctx : Context
            The state the rates were computed in.
        indices : sequence of int
            Distinct candidates.
        tissue : Tissue
            Working copy of the current equilibrium, rest lengths advanced.
        rng : numpy.random.Generator
            The run's generator (unused: no draws).

        Returns
        -------
        list of Change
            One per index, in the given order.
        """
        pairs, distance = self._cached(ctx)
        idx = np.asarray(indices, dtype=np.int64)
        new = pairs[idx]
        rule = ctx.link_rule(tissue, new)
        f_star = np.broadcast_to(np.asarray(rule["f_star"], dtype=float), (len(idx),))
        if ctx.hardened is not None:
            f_star = np.where(ctx.hardened[new[:, 0]] | ctx.hardened[new[:, 1]], f_star * ctx.params.hardening, f_star)
        tissue.add_links(new, k1=rule["k1"], k2=rule["k2"], k3=rule["k3"], f_star=f_star)
        return [Change(tissue, a=int(a), b=int(b), value=float(distance[i]))
                for i, (a, b) in zip(idx.tolist(), new.tolist(), strict=True)]


def builtin_events() -> list:
    """The event types ``Plasticity(params)`` runs by default: ``[LinkRemoval(), LinkInsertion()]``.

    Returns
    -------
    list
        New instances, removal first (the order of the Gillespie draw).
    """
    return [LinkRemoval(), LinkInsertion()]
