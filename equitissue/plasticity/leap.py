"""Leap mode: several link events per re-equilibration, in the spirit of tau-leaping.

The exact engine (:mod:`.engine`) re-equilibrates after every event and
computes all rates afresh. In leap mode (``Plasticity.run(..., leap=eps)``)
one step draws a window of events with the rates of its start frozen, applies
them together and re-equilibrates once. The window is built event by event
with the same draws as Gillespie (a wait from the total rate ``R``, then the
event), and it ends BEFORE the first event that

1. comes later than ``tau(eps)`` after the window's start
   (:func:`relaxation_window`: the predicted change of every removal rate
   through the rest-length relaxation, eq ``linklength``, stays below
   ``eps`` relative),
2. touches a particle within ``hops`` link hops of an event already in the
   window (so no event uses a rate that an earlier event of the window has
   changed by O(1): the force of a removed link is redistributed over its
   neighbourhood, an inserted link stiffens it),
3. would make the particles within ``hops`` of the window's events more than
   a fraction ``eps`` of the tissue (:class:`Exclusion`; this caps the
   number of events per window at about ``eps N / n_k``, ``n_k`` the size
   of a ``hops`` neighbourhood, so the far-field force change they cause is
   bounded with ``eps``),
4. is not a built-in link event (a user event type, e.g. a division or
   extrusion that changes the particle set, is applied singly by the exact
   step), or would cross ``max_wait``, ``until`` or a change of the loads.

The first event of a window is always taken (it is what the exact step would
do), so ``eps -> 0`` gives back one event per equilibrium. A window ends at
the time of its last event; the discarded draw that ended it is not used
again (by the memorylessness of the exponential waits the process restarts
there from fresh rates, as the exact algorithm does after every event).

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

__all__ = ["DEFAULT_HOPS", "Exclusion", "relaxation_window"]

#: Link hops around an event of a window within which no other event of the window may fall.
DEFAULT_HOPS = 2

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
    """The particles within ``hops`` link hops of the events of a window (criteria 2 and 3).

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
        self._indptr, self._indices = adj.indptr, adj.indices
        self.hops, self.limit = int(hops), budget * n
        self.blocked = np.zeros(n, dtype=bool)
        self.count = 0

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
        seen = np.unique(np.array([a, b], dtype=np.int64))
        frontier = seen
        for _ in range(self.hops):
            nb = np.concatenate([self._indices[self._indptr[i]:self._indptr[i + 1]] for i in frontier])
            frontier = np.setdiff1d(nb, seen)
            if len(frontier) == 0:
                break
            seen = np.union1d(seen, frontier)
        return seen

    def admit(self, a: int, b: int, first: bool) -> bool:
        """Take the event at ``(a, b)`` into the window if it conflicts with none there and fits the budget.

        Parameters
        ----------
        a, b : int
            The event's particles.
        first : bool
            The window's first event (always taken).

        Returns
        -------
        bool
            True if taken (its neighbourhood is then blocked).
        """
        if not first and (self.blocked[a] or self.blocked[b]):
            return False
        region = self.region(a, b)
        new = int(np.count_nonzero(~self.blocked[region]))
        if not first and self.count + new > self.limit:
            return False
        self.blocked[region] = True
        self.count += new
        return True
