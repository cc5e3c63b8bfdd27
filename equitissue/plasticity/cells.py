"""Cells that divide and leave: the :class:`Division` and :class:`Extrusion` event types.

Both are event types of the Gillespie engine (:mod:`.protocol`): one
candidate per particle, rates over the current equilibrium, ``apply`` editing
a copy of the tissue through :meth:`Tissue.add_particles`,
:meth:`Tissue.remove_particles` and the link edits, and returning a
:class:`~.protocol.Change` whose ``parents`` maps the new particles to the old.

Rates (1/s, per cell)
---------------------
``rate`` is a float ``r`` or a callable ``ctx -> (N,)``. With a float and
``stress_scale = s`` the rate of cell ``i`` is ``r exp(p_i / s)``, ``p_i`` the
cell's tension (:func:`equitissue.mechanics.cell_tension`, the virial of its
links, ``F0 d0``, tension positive): ``s > 0`` makes stretched cells divide
(or leave) faster and compressed ones slower, ``s < 0`` the reverse (crowding
drives extrusion). ``cell_types`` restricts the candidates to cells with those
labels (:attr:`Tissue.cell_type`); the others have rate 0.

A callable rate is recorded in checkpoints by its import name
(``module:qualname``); a lambda or a local function cannot be restored, and
:meth:`from_json` then says so (pass the event again).

Division
--------
The mother at ``x`` is replaced by two daughters at ``x -+ (offset d0 / 2) a``
along a unit axis ``a`` in the cell's plane (normal ``R e_z``, the sheet's
plane for a planar sheet): ``axis="random"`` (uniform angle, drawn from the
``rng`` given to ``apply``) or ``"stress"`` (the most tensile principal axis of
the cell's virial stress in its plane; random where the two in-plane
principal values agree to 1e-9 relative, e.g. a stress-free cell). Both
daughters keep the mother's orientation and ``cell_type``; the "-" daughter
keeps the mother's index, the "+" daughter is appended (index ``N``). The
mother's links are removed; each former neighbour ``j`` is linked to the
daughter on its side (sign of ``(x_j - x).a``), and the daughters to each
other. A daughter left with no neighbour on its side (a cell at an edge whose
neighbours are all on one side) also gets the neighbour nearest the division
plane, so that it does not hang on its sister alone. All new links are stress
free (:meth:`Tissue.add_links`) with parameters from ``ctx.link_rule``; the
other links keep theirs.

Default ``offset = 0.5``: the daughters start half a cell size apart, each a
quarter of ``d0`` from the mother's centre, well inside the mother's Voronoi
cell (its neighbours are ~``d0`` away, the cell boundary ~``d0/2``), so the
side of every neighbour is unambiguous and the new links do not cross. The
daughter-daughter link is born with rest length ``offset d0``; eq
``linklength`` then relaxes it to ``d0`` at rate ``C``, which pushes the
daughters apart: this is the growth pressure of a dividing patch.

Extrusion
---------
The cell and its links are removed (the remaining particles renumbered,
``parents`` their old indices). A particle with no link has no equilibrium
(nothing holds it), so an extrusion is not allowed to isolate one: a cell
that is the only link partner of a neighbour has rate 0. The same holds for
two cells linked only to each other.
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Callable
from typing import ClassVar

import numpy as np

from ..mechanics.stress import cell_normals, cell_stress, cell_tension, plane_basis
from ..tissue import Tissue
from .protocol import Change, Context, register_event

__all__ = ["DIVISION_AXES", "Division", "Extrusion", "isolates_neighbour"]

#: Cap of the exponent of the stress-dependent rate (float64 exp overflows at 709.8).
_EXP_CAP = 700.0
#: Relative gap of the in-plane principal stresses below which the "stress" axis is random.
_ISOTROPIC = 1e-9
#: The division axes :class:`Division` knows.
DIVISION_AXES = ("random", "stress")

Rate = float | Callable[[Context], np.ndarray]


# ----------------------------------------------------------------- rates
class _CellRate:
    """The per-cell rate law shared by :class:`Division` and :class:`Extrusion`."""

    def __init__(self, owner: str, rate: Rate, stress_scale: float | None, cell_types) -> None:
        self.owner = owner
        if callable(rate):
            if stress_scale is not None:
                raise ValueError(f"{owner}: stress_scale applies to a float rate only (a callable rate is used as is)")
        else:
            rate = _number(f"{owner}: rate", rate, minimum=0.0)
        if stress_scale is not None:
            stress_scale = _number(f"{owner}: stress_scale", stress_scale)
            if stress_scale == 0.0:
                raise ValueError(f"{owner}: stress_scale must be nonzero (None: no stress dependence)")
        self.rate, self.stress_scale = rate, stress_scale
        self.cell_types = None if cell_types is None else _cell_types(owner, cell_types)

    def __call__(self, ctx: Context) -> np.ndarray:
        """Rate of every cell of ``ctx.tissue`` (N,), 1/s."""
        tissue = ctx.tissue
        n = tissue.n_particles
        if callable(self.rate):
            out = _checked_rates(self.owner, self.rate(ctx), n)
        elif self.stress_scale is None:
            out = np.full(n, self.rate)
        else:
            p = cell_tension(tissue)
            out = self.rate * np.exp(np.clip(p / self.stress_scale, -_EXP_CAP, _EXP_CAP))
        if self.cell_types is not None:
            out = np.where(np.isin(tissue.cell_type, self.cell_types), out, 0.0)
        return out

    def to_json(self) -> dict:
        """``rate`` (float, or the callable's import name), ``stress_scale``, ``cell_types``."""
        types = None if self.cell_types is None else [int(c) for c in self.cell_types]
        if callable(self.rate):
            rate: float | dict = {"function": _import_name(self.rate)}
        else:
            rate = float(self.rate)
        return {"rate": rate, "stress_scale": self.stress_scale, "cell_types": types}

    @staticmethod
    def from_json(owner: str, data: dict) -> dict:
        """Keyword arguments of the event's constructor from :meth:`to_json`'s ``rate`` and friends."""
        rate = data["rate"]
        if isinstance(rate, dict):
            rate = _import_function(owner, rate["function"])
        return {"rate": rate, "stress_scale": data.get("stress_scale"), "cell_types": data.get("cell_types")}


def _number(what: str, value, minimum: float | None = None) -> float:
    try:
        out = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{what} must be a number, got {value!r}") from None
    if not math.isfinite(out) or (minimum is not None and out < minimum):
        rule = "finite" if minimum is None else f"finite and >= {minimum}"
        raise ValueError(f"{what} must be {rule}, got {out}")
    return out


def _cell_types(owner: str, values) -> np.ndarray:
    arr = np.asarray(values).reshape(-1)
    if arr.size == 0 or not np.issubdtype(arr.dtype, np.integer) or (arr < 0).any():
        raise ValueError(f"{owner}: cell_types must be non-negative integers, got {values!r}")
    return arr.astype(np.int64)


def _checked_rates(owner: str, values, n: int) -> np.ndarray:
    out = np.asarray(values, dtype=float)
    if out.shape != (n,):
        raise ValueError(f"{owner}: the rate function returned shape {out.shape}, expected ({n},) (one per cell)")
    bad = ~np.isfinite(out) | (out < 0)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ValueError(f"{owner}: the rate function gave {out[i]} for cell {i} (rates must be finite and >= 0)")
    return out


def _import_name(f: Callable) -> str:
    return f"{getattr(f, '__module__', '?')}:{getattr(f, '__qualname__', repr(f))}"


def _import_function(owner: str, name: str) -> Callable:
    module, _, qualname = name.partition(":")
    try:
        obj = importlib.import_module(module)
        for part in qualname.split("."):
            obj = getattr(obj, part)
    except (ImportError, AttributeError, ValueError):
        raise ValueError(f"{owner}: the rate function {name!r} of the checkpoint cannot be imported (a lambda or "
                         "local function is not restorable): pass the event again") from None
    if not callable(obj):
        raise ValueError(f"{owner}: {name!r} is not callable")
    return obj


# ----------------------------------------------------------------- Division
@register_event
class Division:
    """A cell splits into two daughters (module docstring).

    Parameters
    ----------
    rate : float or callable
        Per cell, 1/s: a float (default 0.01) or ``ctx -> (N,)``.
    stress_scale : float, optional
        With a float rate: rate ``r exp(p_i / stress_scale)``, ``p_i`` the
        cell tension (:func:`equitissue.mechanics.cell_tension`, ``F0 d0``).
    cell_types : sequence of int, optional
        Only cells with these labels divide; default all.
    axis : {"random", "stress"}
        Division axis, in the cell's plane.
    offset : float
        Distance between the daughters, in ``d0`` (``ctx.params.d0``, else
        the tissue's mean rest length); in (0, 1), default 0.5.

    Raises
    ------
    ValueError
        A negative or non-finite rate, a zero stress scale, a bad axis,
        offset or cell type.
    """

    name: ClassVar[str] = "division"

    def __init__(self, rate: Rate = 0.01, *, stress_scale: float | None = None, cell_types=None,
                 axis: str = "random", offset: float = 0.5) -> None:
        self._rate = _CellRate("Division", rate, stress_scale, cell_types)
        if axis not in DIVISION_AXES:
            raise ValueError(f"Division: axis must be one of {DIVISION_AXES}, not {axis!r}")
        offset = _number("Division: offset", offset, minimum=0.0)
        if not 0.0 < offset < 1.0:
            raise ValueError(f"Division: offset must be in (0, 1) cell sizes d0, got {offset}")
        self.axis, self.offset = axis, offset

    def __repr__(self) -> str:
        return f"Division({self.to_json()})"

    def rates(self, ctx: Context) -> np.ndarray:
        """Rate of each cell's division (N,), 1/s."""
        return self._rate(ctx)

    def apply(self, ctx: Context, index: int, tissue: Tissue, rng: np.random.Generator) -> Change:
        """Divide cell ``index`` of ``tissue`` (not edited; the edited copy is returned).

        Parameters
        ----------
        ctx : Context
            The state the rates were computed in (``link_rule``, ``params.d0``).
        index : int
            The cell (index into :meth:`rates`).
        tissue : Tissue
            The engine's working copy of the equilibrium (rest lengths advanced).
        rng : numpy.random.Generator
            The run's generator (one uniform for a random axis).

        Returns
        -------
        Change
            ``parents = [0, ..., N-1, index]``; ``a``, ``b`` the daughters
            (``index``, ``N``); ``value`` the mother's tension ``p`` (``F0 d0``).
        """
        m = _cell_index("Division", index, tissue)
        axis = self.division_axis(tissue, m, rng)
        half = 0.5 * self.offset * _d0(ctx, tissue) * axis
        x = tissue.positions[m]
        neighbours = _neighbours(tissue, m)
        minus, plus = _sides(tissue.positions[neighbours] - x, axis, neighbours)
        value = float(cell_tension(tissue, [m])[0])
        work = tissue.copy()
        work.remove_links(_links_of(tissue, m))
        p = int(work.add_particles((x + half)[None], tissue.orientations[m][None], tissue.cell_type[m:m + 1])[0])
        work.positions[m] = x - half
        pairs = np.array([[m, j] for j in minus] + [[p, j] for j in plus] + [[m, p]], dtype=np.int64)
        work.add_links(pairs, **ctx.link_rule(work, pairs))
        parents = np.concatenate([np.arange(tissue.n_particles), [m]])
        return Change(tissue=work, parents=parents, a=m, b=p, value=value)

    def division_axis(self, tissue: Tissue, cell: int, rng: np.random.Generator) -> np.ndarray:
        """The unit division axis of ``cell`` (in its plane, module docstring).

        Parameters
        ----------
        tissue : Tissue
            The state.
        cell : int
            The mother.
        rng : numpy.random.Generator
            Draws the angle of a random axis (one uniform).

        Returns
        -------
        ndarray (3,)
        """
        E = plane_basis(cell_normals(tissue)[cell:cell + 1])[0]  # (3, 2)
        if self.axis == "stress":
            S = E.T @ cell_stress(tissue, [cell])[0] @ E
            values, vectors = np.linalg.eigh(S)
            if values[1] - values[0] > _ISOTROPIC * max(abs(values[0]), abs(values[1])):
                return E @ vectors[:, 1]
        phi = rng.uniform(0.0, math.pi)
        return E @ np.array([math.cos(phi), math.sin(phi)])

    def to_json(self) -> dict:
        """Parameters as JSON (:meth:`from_json` restores them)."""
        return {**self._rate.to_json(), "axis": self.axis, "offset": self.offset}

    @classmethod
    def from_json(cls, data: dict) -> Division:
        """The event :meth:`to_json` described."""
        return cls(**_CellRate.from_json("Division", data), axis=data["axis"], offset=data["offset"])


# ----------------------------------------------------------------- Extrusion
@register_event
class Extrusion:
    """A cell and its links leave the tissue (apoptosis, delamination; module docstring).

    Parameters
    ----------
    rate : float or callable
        Per cell, 1/s: a float (default 0.01) or ``ctx -> (N,)``.
    stress_scale : float, optional
        With a float rate: rate ``r exp(p_i / stress_scale)`` (``< 0``: compressed
        cells leave faster).
    cell_types : sequence of int, optional
        Only cells with these labels leave; default all.

    Raises
    ------
    ValueError
        A negative or non-finite rate, a zero stress scale, a bad cell type.
    """

    name: ClassVar[str] = "extrusion"

    def __init__(self, rate: Rate = 0.01, *, stress_scale: float | None = None, cell_types=None) -> None:
        self._rate = _CellRate("Extrusion", rate, stress_scale, cell_types)

    def __repr__(self) -> str:
        return f"Extrusion({self.to_json()})"

    def rates(self, ctx: Context) -> np.ndarray:
        """Rate of each cell's extrusion (N,), 1/s; 0 where it would isolate a neighbour."""
        out = self._rate(ctx)
        return np.where(isolates_neighbour(ctx.tissue), 0.0, out)

    def apply(self, ctx: Context, index: int, tissue: Tissue, rng: np.random.Generator) -> Change:
        """Remove cell ``index`` of ``tissue`` (not edited; the edited copy is returned).

        Parameters
        ----------
        ctx : Context
            The state the rates were computed in (``link_rule``, ``params.d0``).
        index : int
            The cell (index into :meth:`rates`).
        tissue : Tissue
            The engine's working copy of the equilibrium (rest lengths advanced).
        rng : numpy.random.Generator
            The run's generator (not used).

        Returns
        -------
        Change
            ``parents`` the old index of each remaining particle; ``a`` the
            removed cell (old index); ``value`` its tension ``p`` (``F0 d0``).

        Raises
        ------
        ValueError
            The extrusion would leave a particle without links.
        """
        i = _cell_index("Extrusion", index, tissue)
        if isolates_neighbour(tissue)[i]:
            raise ValueError(f"Extrusion: removing cell {i} would leave a neighbour without links")
        value = float(cell_tension(tissue, [i])[0])
        work = tissue.copy()
        parents = work.remove_particles([i])
        return Change(tissue=work, parents=parents, a=i, value=value)

    def to_json(self) -> dict:
        """Parameters as JSON (:meth:`from_json` restores them)."""
        return self._rate.to_json()

    @classmethod
    def from_json(cls, data: dict) -> Extrusion:
        """The event :meth:`to_json` described."""
        return cls(**_CellRate.from_json("Extrusion", data))


def isolates_neighbour(tissue: Tissue) -> np.ndarray:
    """Whether removing each cell would leave a neighbour with no link (N,) bool.

    Parameters
    ----------
    tissue : Tissue
        The state.

    Returns
    -------
    ndarray (N,) of bool
        True for a cell that is the only link partner of some particle.
    """
    degree = tissue.degree()
    a, b = tissue.links[:, 0], tissue.links[:, 1]
    out = np.zeros(tissue.n_particles, dtype=bool)
    out[a[degree[b] == 1]] = True
    out[b[degree[a] == 1]] = True
    return out


# ----------------------------------------------------------------- geometry
def _cell_index(owner: str, index: int, tissue: Tissue) -> int:
    i = int(index)
    if not 0 <= i < tissue.n_particles:
        raise ValueError(f"{owner}: cell {i} out of range [0, {tissue.n_particles})")
    return i


def _d0(ctx: Context, tissue: Tissue) -> float:
    d0 = getattr(ctx.params, "d0", None)
    if d0 is not None:
        return float(d0)
    return float(tissue.rest_length.mean()) if tissue.n_links else 1.0


def _links_of(tissue: Tissue, cell: int) -> np.ndarray:
    return np.flatnonzero((tissue.links == cell).any(axis=1))


def _neighbours(tissue: Tissue, cell: int) -> np.ndarray:
    ends = tissue.links[_links_of(tissue, cell)]
    return np.where(ends[:, 0] == cell, ends[:, 1], ends[:, 0])


def _sides(offsets: np.ndarray, axis: np.ndarray, neighbours: np.ndarray) -> tuple[list[int], list[int]]:
    """Neighbours on the "-" and "+" side of the division plane (module docstring)."""
    s = offsets @ axis
    plus = s > 0
    minus_side, plus_side = neighbours[~plus].tolist(), neighbours[plus].tolist()
    if len(neighbours) >= 2 and (not minus_side or not plus_side):
        nearest = int(neighbours[np.argmin(np.abs(s))])
        (minus_side if not minus_side else plus_side).append(nearest)
    return minus_side, plus_side
