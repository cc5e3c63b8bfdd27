"""Loads that change during a plasticity run: :class:`LoadSchedule`.

``Plasticity.run(loads=...)`` accepts

* a :class:`~equitissue.Loads` (or None): held constant;
* a list of ``(time, Loads)``: piecewise constant, each in force from its
  time (s) until the next; the first time must be 0, times increasing;
* a callable ``f(t) -> Loads`` with ``load_interval`` ``dt``: evaluated at
  ``t = 0, dt, 2 dt, ...`` and piecewise constant in between (the function
  is called once per interval, when the run reaches it).

A change of loads is a deterministic step of the Gillespie loop: a drawn
wait that reaches the next change time is cut there (as the capped wait
is, exact by memorylessness), the rest lengths advance to it, the new loads
take over and the tissue is re-equilibrated under them (logged as
:attr:`~.events.EventKind.LOAD_CHANGE`). Scheduled loads are built for the
run's initial particles; after events that change the particle set they are
carried over by the lineage of each particle (:meth:`Loads.remap`).

A list is stored in checkpoints; a function cannot be: resume such a run
with ``Plasticity.resume(..., loads=f)`` (refused with a message otherwise).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

from ..errors import InvalidLoadsError
from ..loads import Loads

__all__ = ["LoadSchedule", "require_plastic"]


def require_plastic(loads: Loads) -> None:
    """Refuse loads a plastic run cannot carry: a per-link ``rest_scale`` (the run changes the links).

    Parameters
    ----------
    loads : Loads
        Loads of a plastic run (constant, a schedule's entry, or a loads function's value).

    Raises
    ------
    InvalidLoadsError
        ``loads.rest_scale`` is set.
    """
    if loads.rest_scale is not None:
        raise InvalidLoadsError("rest_scale", "is one factor per link, and a plastic run removes and inserts "
                                "links: not supported in Plasticity.run (scale tissue.rest_length instead)")


class LoadSchedule:
    """When and to what the loads of a run change (module docstring).

    Parameters
    ----------
    times : sequence of float
        Change times of a list schedule (s, first 0, increasing); empty for
        constant loads or a function.
    table : sequence of Loads
        The loads from each of ``times``.
    function : callable or None
        ``f(t) -> Loads`` (then ``interval`` is required).
    interval : float or None
        Time between evaluations of ``function``, s.

    Raises
    ------
    ValueError
        Times not starting at 0 or not increasing, a non-positive
        ``interval``, a function without ``interval``.
    """

    def __init__(self, times: Sequence[float] = (), table: Sequence[Loads] = (), function: Callable | None = None,
                 interval: float | None = None) -> None:
        times = [float(t) for t in times]
        if times and (times[0] != 0.0 or any(b <= a for a, b in zip(times, times[1:], strict=False))):
            raise ValueError(f"load schedule times must start at 0 and increase, got {times}")
        if any(not isinstance(x, Loads) for x in table):
            raise ValueError("a load schedule is a list of (time, Loads) pairs")
        for x in table:
            require_plastic(x)
        if function is not None and not (interval is not None and math.isfinite(interval) and interval > 0):
            raise ValueError(f"loads given as a function of time need load_interval > 0 (s), got {interval!r}")
        self.times, self.table, self.function, self.interval = times, list(table), function, interval

    @classmethod
    def of(cls, loads, load_interval: float | None = None) -> LoadSchedule | None:
        """The schedule of a ``loads=`` argument; None for constant loads (a Loads or None).

        Parameters
        ----------
        loads : Loads, list of (float, Loads), callable or None
            As :meth:`Plasticity.run` takes it.
        load_interval : float, optional
            Evaluation interval of a callable, s.

        Returns
        -------
        LoadSchedule or None

        Raises
        ------
        ValueError
            A malformed schedule (as the constructor).
        """
        if loads is None or isinstance(loads, Loads):
            return None
        if callable(loads):
            return cls(function=loads, interval=load_interval)
        try:
            times, table = zip(*[(t, x) for t, x in loads], strict=True) if len(loads) else ((), ())
        except (TypeError, ValueError):
            raise ValueError("loads must be a Loads, a list of (time, Loads) pairs or a function of time") from None
        return cls(times, table)

    @property
    def stored(self) -> bool:
        """True for a list schedule (it goes into checkpoints), False for a function."""
        return self.function is None

    def at(self, t: float) -> Loads:
        """The loads in force at time ``t`` (s).

        Parameters
        ----------
        t : float
            Time, s; a function is evaluated at the start of the interval holding ``t``.

        Returns
        -------
        Loads
            A copy.

        Raises
        ------
        ValueError
            The function did not return a Loads.
        """
        if self.function is None:
            return self.table[int(np.searchsorted(self.times, t, side="right")) - 1].copy()
        start = math.floor(t / self.interval + 1e-12) * self.interval
        out = self.function(start)
        if not isinstance(out, Loads):
            raise ValueError(f"the loads function returned {type(out).__name__} at t = {start}, not a Loads")
        require_plastic(out)
        return out.copy()

    def next_change(self, t: float) -> float | None:
        """The first change time after ``t`` (s), or None.

        Parameters
        ----------
        t : float
            Time, s.

        Returns
        -------
        float or None
        """
        if self.function is not None:
            return (math.floor(t / self.interval + 1e-12) + 1) * self.interval
        later = [x for x in self.times if x > t]
        return later[0] if later else None

    def to_arrays(self) -> dict[str, np.ndarray]:
        """The list's loads as arrays ``schedule<k>/<field>`` (for checkpoints).

        Returns
        -------
        dict of ndarray
        """
        out = {}
        for k, loads in enumerate(self.table):
            out.update(loads.to_arrays(f"schedule{k}/"))
        return out

    def to_json(self) -> dict:
        """Times, or the function's name and interval (it cannot be stored).

        Returns
        -------
        dict
        """
        if self.function is None:
            return {"times": self.times}
        f = self.function
        return {"function": f"{getattr(f, '__module__', '?')}.{getattr(f, '__qualname__', type(f).__name__)}",
                "interval": self.interval}

    @classmethod
    def restore(cls, data: dict, arrays: dict, function: Callable | None) -> LoadSchedule:
        """Inverse of :meth:`to_json` / :meth:`to_arrays`.

        Parameters
        ----------
        data : dict
            :meth:`to_json` output.
        arrays : dict of ndarray
            Holding :meth:`to_arrays` output.
        function : callable or None
            The function of a function schedule (not stored).

        Returns
        -------
        LoadSchedule

        Raises
        ------
        ValueError
            A function schedule without ``function``.
        """
        if "times" in data:
            table = []
            for k in range(len(data["times"])):
                table.append(Loads.from_arrays(None, arrays, f"schedule{k}/"))
            return cls(data["times"], table)
        if function is None:
            raise ValueError(f"the run's loads were the function {data['function']}, which a checkpoint cannot "
                             "store: pass it again (Plasticity.resume(..., loads=f))")
        return cls(function=function, interval=data["interval"])
