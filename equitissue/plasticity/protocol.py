"""The event protocol of the Gillespie engine: what an event type provides.

An event type is any object with

* ``name`` (class attribute, str): the key under which checkpoints record it
  and :func:`event_type` finds its class again;
* ``rates(ctx)``: the rate of each of its candidate events in the current
  state, a 1-d float array (1/s, finite, >= 0; may be empty);
* ``apply(ctx, index, tissue, rng)``: perform candidate ``index`` on
  ``tissue`` (a working copy of the current equilibrium, rest lengths already
  advanced over the wait, eq ``linklength``) and return a :class:`Change`;
* ``to_json()`` / ``from_json(data)``: its parameters as JSON, so a checkpoint
  names and restores it;
* optionally ``on_particles_changed(parents)``: called by the engine after
  any event that changed the particle set (``Change.parents``), e.g. to drop
  a cache indexed by particle.

One Gillespie step concatenates the rates of all event types in the order
given to the engine, draws the wait from their total and picks one event with
probability proportional to its rate (the paper's section "Plasticity"). New
links get their parameters from a :data:`LinkRule`. Register a user type with
:func:`register_event` so that checkpoints can restore it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, ClassVar, Protocol, runtime_checkable

import numpy as np

from ..loads import Loads
from ..tissue import Tissue

__all__ = ["Change", "Context", "EventType", "default_link_rule", "event_type", "register_event"]


@dataclass(frozen=True)
class Context:
    """The state an event type sees when it computes rates or applies an event.

    Attributes
    ----------
    tissue : Tissue
        The current equilibrium (read only).
    reactions : ndarray (N, 3)
        Reaction forces of the fixed coordinates and anchors there, ``F0``.
    time : float
        Simulated time, s.
    loads : Loads
        The loads in force at ``time``.
    params : Any
        The run's resolved :class:`~equitissue.plasticity.PlasticityParams`.
    link_rule : LinkRule
        Parameters of new links.
    hardened : ndarray (N,) of bool or None
        Particles whose links have ``F*`` multiplied by ``params.hardening``
        (the built-in insertion applies it to new links); None: none.
    """

    tissue: Tissue
    reactions: np.ndarray
    time: float
    loads: Loads
    params: Any
    link_rule: LinkRule
    hardened: np.ndarray | None = None


@dataclass(frozen=True)
class Change:
    """What one applied event did.

    Attributes
    ----------
    tissue : Tissue
        The edited tissue (the working copy passed to ``apply``, or a new one).
    parents : ndarray (N_new,) of int or None
        Where the particle set changed: for each particle of ``tissue`` the
        index of the particle it comes from in the state before the event (a
        daughter of a division points at its mother; -1 for a particle without
        a parent). None: the particles are the same.
    removed_link : int
        Index (before the event) of a link the event removed, or -1. The
        engine may use it to relax the removal gradually.
    a, b : int
        Particles to log for the event (-1 if none).
    value : float
        A number to log for the event (NaN if none).
    """

    tissue: Tissue
    parents: np.ndarray | None = None
    removed_link: int = -1
    a: int = -1
    b: int = -1
    value: float = float("nan")


#: Parameters of new links: ``rule(tissue, pairs)`` with ``pairs`` an (P, 2)
#: int array returns ``{"k1", "k2", "k3", "f_star": ndarray (P,)}``.
LinkRule = Callable[[Tissue, np.ndarray], dict[str, np.ndarray]]


def default_link_rule(tissue: Tissue, pairs: np.ndarray) -> dict[str, np.ndarray]:
    """New links take the tissue's ``link_defaults`` (k1, k2, k3, f_star).

    Parameters
    ----------
    tissue : Tissue
        The tissue the links are added to.
    pairs : ndarray (P, 2) of int
        The new links' particles.

    Returns
    -------
    dict of str to ndarray (P,)

    Raises
    ------
    ValueError
        A default is missing (the tissue was built with per-link arrays):
        pass a ``link_rule``.
    """
    out = {}
    for name in ("k1", "k2", "k3", "f_star"):
        value = tissue.link_defaults.get(name)
        if value is None:
            raise ValueError(f"tissue has per-link {name} and no default for new links: pass a link_rule")
        out[name] = np.full(len(pairs), float(value))
    return out


@runtime_checkable
class EventType(Protocol):
    """An event type of the Gillespie engine (module docstring)."""

    name: ClassVar[str]

    def rates(self, ctx: Context) -> np.ndarray:
        """Rate of each candidate event, 1/s."""
        ...

    def apply(self, ctx: Context, index: int, tissue: Tissue, rng: np.random.Generator) -> Change:
        """Perform candidate ``index`` on ``tissue``.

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
        ...

    def to_json(self) -> dict:
        """Parameters as JSON."""
        ...


_REGISTRY: dict[str, type] = {}


def register_event(cls: type) -> type:
    """Register an event type class under its ``name`` (usable as a decorator).

    Raises
    ------
    ValueError
        ``cls`` has no ``name``, lacks ``rates``/``apply``/``to_json``/
        ``from_json``, or another class is registered under that name.
    """
    name = getattr(cls, "name", None)
    if not isinstance(name, str) or not name:
        raise ValueError(f"event type {cls.__name__} needs a class attribute name (str)")
    missing = [m for m in ("rates", "apply", "to_json", "from_json") if not callable(getattr(cls, m, None))]
    if missing:
        raise ValueError(f"event type {cls.__name__} lacks {', '.join(missing)}")
    if _REGISTRY.get(name, cls) is not cls:
        raise ValueError(f"another event type is registered as {name!r}: {_REGISTRY[name].__name__}")
    _REGISTRY[name] = cls
    return cls


def event_type(name: str) -> type:
    """The event type class registered as ``name``.

    Raises
    ------
    KeyError
        Nothing is registered under ``name`` (the message says how to register it).
    """
    try:
        return _REGISTRY[name]
    except KeyError:
        raise KeyError(f"no event type registered as {name!r} (known: {sorted(_REGISTRY)}); "
                       "import the module that defines it, or register it with register_event") from None
