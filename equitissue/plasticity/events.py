"""The Gillespie draw of one plasticity step and the kinds of step it yields.

A step waits an exponential time with the total rate ``R`` of all possible
events, ``P(tau) = R exp(-R tau)`` (the paper's formula is misprinted), and
then picks an event with probability proportional to its rate: a link
removal (eqs ``link_removal``, ``link_removal2``) or insertion (eqs
``link_insert``, ``link_insert2``). A wait longer than ``max_wait`` is cut
(no event: a capped wait), and a wait past the end of the run is cut at the
end (the final advance); in both cases only the rest lengths advance
(eq ``linklength``). :class:`EventKind` names the four kinds; its integer
values are the ``kind`` column of the stored event log
(:mod:`equitissue.plasticity.observers`).

Random numbers are drawn in a fixed order per step (the wait, then the
event choice if there is an event; the rest-length noise follows), so a
seed fixes the trajectory bit for bit. Design notes: ``docs/design.md``.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np

from .rates import Rates

__all__ = ["EVENT_KINDS", "FIRST_USER_CODE", "Event", "EventKind", "choose_event", "choose_index", "event_codes",
           "waiting_time"]


class EventKind(enum.IntEnum):
    """Kinds of plasticity step (``kind`` column of ``events.npz``).

    An ``IntEnum``, so stored logs stay plain integers.
    """

    #: A link removed (eqs ``link_removal``, ``link_removal2``).
    REMOVAL = 0
    #: A link inserted (eqs ``link_insert``, ``link_insert2``).
    INSERTION = 1
    #: Wait cut at ``max_wait``: no event, rest lengths advanced.
    CAPPED_WAIT = 2
    #: Wait cut at the end of the run (``until``): no event.
    FINAL_ADVANCE = 3

    @property
    def label(self) -> str:
        """Lower-case name, e.g. ``"removal"`` (the values of :data:`EVENT_KINDS`)."""
        return self.name.lower()

    @property
    def is_event(self) -> bool:
        """True for link events (removal, insertion), False for waits."""
        return self in (EventKind.REMOVAL, EventKind.INSERTION)


#: Names of the ``kind`` codes of the event log, ``{code: label}``.
EVENT_KINDS: dict[int, str] = {int(k): k.label for k in EventKind}

#: First ``kind`` code given to event types other than the built-in removal and insertion (in the
#: order of the run's event types; their names are the run's ``event_names``).
FIRST_USER_CODE = 8


def event_codes(events) -> tuple[list[int], dict[int, str]]:
    """The log code of each event type of a run, and the name of every code used.

    The built-in :class:`~equitissue.plasticity.link_events.LinkRemoval` and
    :class:`~equitissue.plasticity.link_events.LinkInsertion` log their
    :class:`EventKind` (0, 1); any other type (or a second instance of a
    built-in) gets the next code from :data:`FIRST_USER_CODE` on.

    Parameters
    ----------
    events : sequence of EventType
        The run's event types, in order.

    Returns
    -------
    codes : list of int
        One per event type.
    names : dict of int to str
        ``{code: name}`` for the codes of ``events`` and of the waits
        (``capped_wait``, ``final_advance``).
    """
    codes, names, free = [], {}, FIRST_USER_CODE
    for ev in events:
        code = getattr(ev, "code", None)
        if isinstance(code, EventKind) and code.is_event and int(code) not in names:
            c = int(code)
        else:
            c, free = free, free + 1
        codes.append(c)
        names[c] = ev.name
    for k in (EventKind.CAPPED_WAIT, EventKind.FINAL_ADVANCE):
        names[int(k)] = k.label
    return codes, dict(sorted(names.items()))


@dataclass(frozen=True)
class Event:
    """What one step does to the links.

    Attributes
    ----------
    kind : EventKind
        What happened.
    a, b : int
        Particles of the removed or inserted link (-1 for waits).
    value : float
        Removal: the Bell force ``F_l`` (``F0``); insertion: the pair
        distance (cell sizes); NaN for waits.
    removed : int
        Index of the removed link (-1 unless ``kind`` is ``REMOVAL``).
    """

    kind: EventKind
    a: int = -1
    b: int = -1
    value: float = math.nan
    removed: int = -1

    def describe(self) -> str:
        """The step in words, for error messages (e.g. ``"removal of link (3, 7)"``).

        Returns
        -------
        str
            A phrase naming the kind and, for link events, the link.
        """
        if self.kind is EventKind.REMOVAL:
            return f"removal of link ({self.a}, {self.b})"
        if self.kind is EventKind.INSERTION:
            return f"insertion of link ({self.a}, {self.b})"
        return "a capped wait" if self.kind is EventKind.CAPPED_WAIT else "the final advance"


def waiting_time(total: float, rng: np.random.Generator, now: float, until: float | None,
                 max_wait: float | None) -> tuple[float, EventKind | None]:
    """Draw the waiting time of a step and whether it is cut.

    Draws one standard exponential from ``rng`` when ``total > 0`` (none
    otherwise).

    Parameters
    ----------
    total : float
        Total rate ``R`` of all events, 1/s.
    rng : numpy.random.Generator
        The run's random source.
    now : float
        Current time, s (``1/B = 1 s``).
    until : float or None
        End of the run, s (None: open-ended).
    max_wait : float or None
        Cap on the wait, s (None: no cap).

    Returns
    -------
    wait : float
        The wait in s: exponential with rate ``R``, cut at ``max_wait`` and
        at ``until - now``; ``inf`` when ``R = 0`` and nothing cuts it.
    kind : EventKind or None
        ``CAPPED_WAIT`` or ``FINAL_ADVANCE`` when the wait was cut, None
        when an event follows.
    """
    wait = rng.standard_exponential() / total if total > 0 else math.inf
    kind = None
    if max_wait is not None and wait > max_wait:
        wait, kind = max_wait, EventKind.CAPPED_WAIT
    if until is not None and now + wait >= until:
        wait, kind = until - now, EventKind.FINAL_ADVANCE
    return wait, kind


def choose_event(rates: Rates, rng: np.random.Generator) -> Event:
    """Pick the event of a step with probability proportional to its rate.

    Draws one uniform number from ``rng``.

    Parameters
    ----------
    rates : Rates
        The step's rates (removals, then insertion candidates), with
        ``rates.total > 0`` (1/s).
    rng : numpy.random.Generator
        The run's random source.

    Returns
    -------
    Event
        A removal (link particles, Bell force, link index) or an insertion
        (candidate particles, distance).
    """
    idx = choose_index(rates.every, rates.total, rng)
    n_removal = len(rates.removal)
    if idx < n_removal:
        a, b = rates.links[idx]
        return Event(EventKind.REMOVAL, int(a), int(b), float(rates.force[idx]), idx)
    a, b = rates.candidates[idx - n_removal]
    return Event(EventKind.INSERTION, int(a), int(b), float(rates.distance[idx - n_removal]))


def choose_index(every: np.ndarray, total: float, rng: np.random.Generator) -> int:
    """Index of the event of a step, drawn with probability proportional to its rate.

    Draws one uniform number from ``rng``.

    Parameters
    ----------
    every : ndarray (M,)
        The rates of every candidate event of the step, 1/s (those of all
        event types, concatenated in their order).
    total : float
        ``every.sum()``, > 0.
    rng : numpy.random.Generator
        The run's random source.

    Returns
    -------
    int
        Index into ``every``.
    """
    choice = rng.random() * total
    return min(int(np.searchsorted(np.cumsum(every), choice, side="right")), len(every) - 1)
