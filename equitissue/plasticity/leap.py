"""Leap mode: several link events per re-equilibration, in the spirit of tau-leaping.

The exact engine (:mod:`.engine`) re-equilibrates after every event and
computes all rates afresh. In leap mode (``Plasticity.run(..., leap=eps)``)
one step draws a window of events with the rates of its start frozen, applies
them together and re-equilibrates once. The window's link events are drawn
as in Gillespie (a wait from their total rate, then the event), and the
first event of any other type (e.g. a division or extrusion, which changes
the particle set) once from those types' total: at frozen rates the two
processes are independent. The window is *cut* (its time advanced to the
cut, its events applied) at the earliest of

1. ``tau(eps)`` after its start (:func:`relaxation_window`: the predicted
   change of every removal rate through the rest-length relaxation, eq
   ``linklength``, stays below ``eps`` relative),
2. the event of another type, which then happens at the cut, as an exact
   step on the re-equilibrated window,
3. ``until``, a change of the loads, or a wait longer than ``max_wait``;
   the first two are then taken as exact steps at the cut.

These times are fixed before the draw that passes them is looked at, so a
cut discards nothing. Before that, the window ENDS at its last event

4. before a drawn link event that touches a particle within ``hops`` link
   hops of an event already in the window (so no event uses a rate that an
   earlier event of the window has changed by O(1): the force of a removed
   link is redistributed over its neighbourhood, an inserted link stiffens
   it), with ``conflicts="end"``,
5. once one more neighbourhood of the window's mean size would make the
   particles within ``hops`` of its events more than a fraction ``eps`` of
   the tissue (:class:`Exclusion`; this caps the number of events per window
   at about ``eps N / n_k``, ``n_k`` the size of a ``hops`` neighbourhood, so
   the far-field force change they cause is bounded with ``eps``). This end
   depends on the events already in the window only.

The first event of a window is always taken (it is what the exact step would
do), so ``eps -> 0`` gives back one event per equilibrium. A window that
ends before a draw (4) discards it (by the memorylessness of the exponential
waits the process restarts there from fresh rates, as the exact algorithm
does after every event; what this discards is a look at the next draw, which
disfavours events next to earlier ones of the window; the reason criterion 2
is a cut: ending before a due division and redrawing made divisions rarer by
about the number of events per window).

Conflicts (``conflicts``). With ``"end"`` criterion 4 ends the
window, so a window holds about ``sqrt(N / n_k)`` events (a birthday problem:
``studies/BENCHMARKS.md``, "Leap mode"), and the number of re-equilibrations
per simulated second grows as ``N^(1/2)``. With ``"defer"`` (the default;
both rules agree with exact Gillespie at eps 0.2, 1100 cells,
``studies/RESULTS.md``) a conflicting draw is discarded and the window goes
on; only criteria 1-3 and 5 end it, so it holds up to about ``eps N / n_k``
events. The blocked neighbourhood of an event is then *paused* from the
event's time ``t_e`` to the window's end ``t_w``: the candidates touching it
had rates the event changed by O(1), which are not known before the
re-equilibration. Each particle carries the
time it lost, its *lag* ``t_w - t_e`` (``State.lag``, checkpointed). The
next window first *catches up*: every candidate with lag ``L`` (the larger
of its two particles') draws its first firing from its fresh rate ``r``,
``u ~ Exp(r)``, and fires if ``u < L``; those firings are admitted in the
order of their times ``t - L + u`` (each through the exclusion, a
conflicting one pauses again; the budget does not stop them, the time they
make up for is owed) and logged at the window's start. By the
memorylessness of each candidate's clock, a candidate that does not fire
just takes part in the window. Nothing is lost (every candidate runs for
all of simulated time); an event in a paused neighbourhood comes later
than in the exact algorithm, by at most one window (``t_w - t_e <=
tau(eps)``, the window over which the rest-length drift changes no rate by
more than ``eps``). A run of :data:`DEFER_GUARD` discarded draws in a row
ends a window (all candidates blocked: it would not end otherwise when
``eps N`` covers the tissue).

What is NOT controlled by ``eps``: the far-field change of the rates more
than ``hops`` away from an event (it decays with distance in an elastic
sheet), and the change of insertion rates, which depend on positions only
(eq ``link_insert``) and move only through the re-equilibration. The
work-precision study ``studies/leap.py`` measures what this does to the
statistics of Figs. 5 and 8.

Units: time in s (``1/B = 1 s``), lengths in cell sizes, forces in ``F0``.
"""

from __future__ import annotations

import math

import numpy as np

from ..tissue import Tissue
from .params import PlasticityParams

__all__ = ["CONFLICTS", "DEFAULT_HOPS", "DEFER_GUARD", "Exclusion", "catch_up", "relaxation_window"]

#: Link hops around an event of a window within which no other event of the window may fall.
DEFAULT_HOPS = 2

#: What a window does at a conflict (criterion 4): ``"end"`` it, or ``"defer"`` the neighbourhood (module docstring).
CONFLICTS = ("end", "defer")

#: Discarded (conflicting) draws in a row that end a ``"defer"`` window.
DEFER_GUARD = 100

#: Longest window the rest-length criterion allows, s (rates then are limited by the other criteria).
_TAU_CAP = 1.0e6


def relaxation_window(tissue: Tissue, params: PlasticityParams, eps: float) -> float:
    """The longest window over which every removal rate changes by less than ``eps`` through eq ``linklength``.

    Over a window ``tau`` the rest length of link ``l`` moves by
    ``|ell_l - d0| (1 - e^{-C tau})`` on average (eq ``linklength``) plus
    noise of standard deviation ``s(tau) = sqrt(sigma/(2C) (1 - e^{-2 C tau}))``;
    at fixed positions its Bell force (eq ``link_removal``) changes by
    ``k3_l`` times that, so its removal rate by the factor
    ``exp(k3_l dell / F*_l)``. The prediction ``dell = |ell - d0| x + s``
    (``x = 1 - e^{-C tau}``, the mean drift plus one standard deviation) must
    keep ``exp(k3 dell / F*) - 1 <= eps`` for every link; the largest such
    ``tau`` is found by bisection in ``x`` (the condition is monotone).

    Parameters
    ----------
    tissue : Tissue
        The current equilibrium.
    params : PlasticityParams
        Resolved (``d0``, ``relaxation_rate`` ``C``, ``sigma``).
    eps : float
        Largest predicted relative change of a rate, > 0.

    Returns
    -------
    float
        ``tau`` in s (at most 1e6; 0 when even an instant is too long, which
        cannot happen for ``eps > 0`` without noise).
    """
    if tissue.n_links == 0:
        return _TAU_CAP
    C, sigma = float(params.relaxation_rate), float(params.sigma)
    allowed = tissue.f_star / tissue.k3 * math.log1p(eps)  # largest rest-length change per link
    drift = np.abs(tissue.rest_length - params.d0)

    def fits(x: float) -> bool:
        noise = math.sqrt(sigma / (2.0 * C) * x * (2.0 - x)) if C > 0 else math.sqrt(sigma * x)
        return bool(np.all(drift * (x if C > 0 else 0.0) + noise <= allowed))

    if C > 0 and fits(1.0):
        return _TAU_CAP
    lo, hi = 0.0, 1.0 if C > 0 else _TAU_CAP
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if fits(mid) else (lo, mid)
    if C > 0:
        return min(-math.log1p(-lo) / C, _TAU_CAP)
    return lo


class Exclusion:
    """The particles within ``hops`` link hops of the events of a window (criteria 4 and 5).

    Parameters
    ----------
    tissue : Tissue
        The window's starting equilibrium (its links define the hops).
    hops : int
        Neighbourhood radius in link hops, >= 0.
    budget : float
        Largest fraction of the particles the neighbourhoods may cover (``eps``).
    """

    def __init__(self, tissue: Tissue, hops: int, budget: float) -> None:
        n = tissue.n_particles
        adj = tissue.adjacency()
        self._indptr, self._indices = adj.indptr.tolist(), adj.indices.tolist()  # Python lists: region() is per event
        self.hops, self.limit = int(hops), budget * n
        self.blocked = np.zeros(n, dtype=bool)
        self.since = np.zeros(n)
        self.count = 0
        self.taken = 0

    def region(self, a: int, b: int) -> np.ndarray:
        """Particles within ``hops`` of ``a`` or ``b`` (indices, unique).

        Parameters
        ----------
        a, b : int
            The event's particles.

        Returns
        -------
        ndarray of int
        """
        indptr, indices = self._indptr, self._indices
        seen = {int(a), int(b)}
        frontier = seen
        for _ in range(self.hops):
            reached = set()
            for i in frontier:
                reached.update(indices[indptr[i]:indptr[i + 1]])
            frontier = reached - seen
            if not frontier:
                break
            seen |= frontier
        return np.array(sorted(seen), dtype=np.int64)

    def conflicts(self, a: int, b: int) -> bool:
        """Whether ``a`` or ``b`` lies in the neighbourhood of an event already in the window (criterion 4).

        Parameters
        ----------
        a, b : int
            The event's particles.

        Returns
        -------
        bool
        """
        return bool(self.blocked[a] or self.blocked[b])

    @property
    def full(self) -> bool:
        """True once another neighbourhood of the window's mean size would overfill the budget (criterion 5).

        Decided from the events already taken, not from the next draw; on average the window
        holds as many events as when it ended before the draw that would overfill it.
        """
        return self.taken > 0 and self.count + self.count / self.taken > self.limit

    def admit(self, a: int, b: int, first: bool, time: float = 0.0) -> bool:
        """Take the event at ``(a, b)`` into the window unless it conflicts with one there.

        The budget is not asked here: the window ends once it is :attr:`full`, which depends
        only on the events already taken, not on the draw that would come next.

        Parameters
        ----------
        a, b : int
            The event's particles.
        first : bool
            The window's first event (always taken).
        time : float
            The event's time, s: newly blocked particles are paused from it (:meth:`lags`).

        Returns
        -------
        bool
            True if taken (its neighbourhood is then blocked).
        """
        if not first and self.conflicts(a, b):
            return False
        region = self.region(a, b)
        region = region[~self.blocked[region]]
        self.blocked[region] = True
        self.since[region] = time
        self.count += len(region)
        self.taken += 1
        return True

    def lags(self, end: float) -> np.ndarray:
        """The time each particle was paused for in a window ending at ``end`` (``"defer"``).

        Parameters
        ----------
        end : float
            The window's end (its last event's time), s.

        Returns
        -------
        ndarray (N,) of float
            ``end - t_e`` for a particle blocked by an event at ``t_e``, else 0; s.
        """
        return np.where(self.blocked, np.maximum(end - self.since, 0.0), 0.0)


def catch_up(lag: np.ndarray, ends: np.ndarray, rates: np.ndarray, rng: np.random.Generator
             ) -> tuple[np.ndarray, np.ndarray]:
    """The candidates that fire within the time their particles lost (``"defer"``, module docstring).

    Parameters
    ----------
    lag : ndarray (N,) of float
        Each particle's lag, s (:meth:`Exclusion.lags` of the last window).
    ends : ndarray (C, 2) of int
        The particles of each candidate of one event type.
    rates : ndarray (C,) of float
        Their fresh rates, 1/s.
    rng : numpy.random.Generator
        One exponential is drawn per candidate with a lag and a positive rate, in index order.

    Returns
    -------
    index : ndarray of int
        The candidates that fire.
    early : ndarray of float
        How long before the window's start each fires, s (``L - u`` > 0).
    """
    lag_c = np.maximum(lag[ends[:, 0]], lag[ends[:, 1]]) if len(ends) else np.zeros(0)
    owed = np.flatnonzero((lag_c > 0) & (rates > 0))
    u = rng.standard_exponential(len(owed)) / rates[owed]
    fired = u < lag_c[owed]
    return owed[fired], (lag_c[owed] - u)[fired]
