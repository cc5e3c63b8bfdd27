"""The rates of the plasticity rules and the rest-length process (pure functions).

* :func:`bell_force`, :func:`removal_rates`: link removal at rate
  ``A exp(F_l / F*_l) (1 - alpha (u_l.p)^2)`` (eqs ``link_removal``,
  ``link_removal2``).
* :func:`insertion_candidates`, :func:`insertion_rates`: insertion between
  unlinked Delaunay neighbours closer than ``d_max`` at rate
  ``B (1 - d/d_max) (1 - alpha + alpha (u.p)^2)`` (eqs ``link_insert``,
  ``link_insert2``); in 2D a candidate crossing an existing link is not a
  candidate (segment-crossing test, reference code).
* :func:`step_rates`: all of them for one Gillespie step (:class:`Rates`).
* :func:`advance_rest_lengths`: the exact Ornstein-Uhlenbeck transition of
  eq ``linklength``, ``d ell/dt = C (d0 - ell) + xi``.

Units: lengths in cell sizes ``d0``, forces in ``F0 = k3 d0``, rates in 1/s
(time unit ``1/B = 1 s``). Design notes: ``docs/design.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from ..build import delaunay_links
from ..mechanics.paper_form import link_forces
from ..tissue import Tissue, pair_keys
from .params import FORCE_RULES, PlasticityParams

__all__ = [
    "Rates",
    "advance_rest_lengths",
    "bell_force",
    "insertion_candidates",
    "insertion_rates",
    "removal_rates",
    "step_rates",
]

#: Cap of the exponent of Bell's rule (float64 ``exp`` overflows at 709.8).
_EXP_CAP = 700.0


def bell_force(tissue: Tissue, rule: str = "axial") -> tuple[np.ndarray, np.ndarray]:
    """The force ``F_l`` of Bell's rule (eq ``link_removal``) for every link.

    Parameters
    ----------
    tissue : Tissue
        The current (equilibrium) state.
    rule : {"axial", "magnitude", "reference"}, default "axial"
        Which force (:mod:`equitissue.plasticity` defaults): the signed axial force, or the
        magnitude of the link's whole force on end A (with ``"reference"``
        compressed links are also marked unremovable).

    Returns
    -------
    F : ndarray (L,)
        ``"axial"``: ``k3 (d - ell)`` (signed, eq ``Fpara``); ``"magnitude"``
        and ``"reference"``: ``|F_A|`` (:func:`equitissue.link_forces`).
        In ``F0 = k3 d0``.
    removable : ndarray (L,) of bool
        False for compressed links (``d < ell``) under ``"reference"``.

    Raises
    ------
    ValueError
        ``rule`` is not one of ``FORCE_RULES``.
    """
    if rule not in FORCE_RULES:
        raise ValueError(f"force rule must be one of {FORCE_RULES}, not {rule!r}")
    length = tissue.link_lengths()
    removable = np.ones(tissue.n_links, dtype=bool)
    if rule == "axial":
        return tissue.k3 * (length - tissue.rest_length), removable
    F = np.linalg.norm(link_forces(tissue)[0], axis=1)
    if rule == "reference":
        removable = length >= tissue.rest_length
    return F, removable


def _polar_factor(u: np.ndarray, p: np.ndarray) -> np.ndarray:
    """``(u.p)^2`` per row."""
    return (u @ p) ** 2


def removal_rates(tissue: Tissue, params: PlasticityParams) -> tuple[np.ndarray, np.ndarray]:
    """Removal rate of every link, ``A exp(F_l/F*_l) (1 - alpha (u.p)^2)``.

    Eqs ``link_removal``, ``link_removal2``. The exponent is capped at 700
    (float64 overflow); links that ``bell_force`` marks unremovable get rate 0.

    Parameters
    ----------
    tissue : Tissue
        The current (equilibrium) state; its per-link ``f_star`` is ``F*_l``.
    params : PlasticityParams
        ``removal_rate`` (``A``), ``force_rule``, ``alpha`` and ``polarity``.

    Returns
    -------
    rates, F : ndarray (L,)
        Rates (1/s) and the Bell forces ``F_l`` used (``F0``).

    Raises
    ------
    ValueError
        ``params.force_rule`` is not one of ``FORCE_RULES``.
    """
    F, removable = bell_force(tissue, params.force_rule)
    rates = params.removal_rate * np.exp(np.minimum(F / tissue.f_star, _EXP_CAP))
    if params.alpha:
        d = tissue.positions[tissue.links[:, 1]] - tissue.positions[tissue.links[:, 0]]
        u = d / np.linalg.norm(d, axis=1)[:, None]
        rates = rates * (1.0 - params.alpha * _polar_factor(u, params.p))
    return np.where(removable, rates, 0.0), F


def _crossing(positions: np.ndarray, cand: np.ndarray, links: np.ndarray) -> np.ndarray:
    """Which candidate segments (C, 2) properly cross a link segment (2D, x-y).

    Broad phase: segments whose midpoints are closer than the sum of their
    half lengths (k-d tree); exact phase: the endpoints of each lie on
    opposite sides of the other (orientation signs). Segments sharing a
    particle never cross.
    """
    out = np.zeros(len(cand), dtype=bool)
    if not len(cand) or not len(links):
        return out
    xy = positions[:, :2]
    ci, li = _nearby_segments(xy, cand, links)
    if not len(ci):
        return out
    P1, P2 = cand[ci, 0], cand[ci, 1]
    Q1, Q2 = links[li, 0], links[li, 1]
    shared = (P1 == Q1) | (P1 == Q2) | (P2 == Q1) | (P2 == Q2)

    def orient(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
        return np.sign((xy[b, 0] - xy[a, 0]) * (xy[c, 1] - xy[a, 1]) - (xy[b, 1] - xy[a, 1]) * (xy[c, 0] - xy[a, 0]))

    cross = (orient(P1, P2, Q1) * orient(P1, P2, Q2) < 0) & (orient(Q1, Q2, P1) * orient(Q1, Q2, P2) < 0)
    out[ci[cross & ~shared]] = True
    return out


def _nearby_segments(xy: np.ndarray, cand: np.ndarray, links: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Index pairs (candidate, link) of segments that may cross (midpoint distance test)."""
    mid_l = 0.5 * (xy[links[:, 0]] + xy[links[:, 1]])
    half_l = 0.5 * np.linalg.norm(xy[links[:, 1]] - xy[links[:, 0]], axis=1)
    mid_c = 0.5 * (xy[cand[:, 0]] + xy[cand[:, 1]])
    half_c = 0.5 * np.linalg.norm(xy[cand[:, 1]] - xy[cand[:, 0]], axis=1)
    if len(links) < len(cand):  # few links to test (those that are not Delaunay edges): loop over them
        li, ci = _ball_pairs(mid_c, mid_l, half_l + half_c.max())
    else:
        ci, li = _ball_pairs(mid_l, mid_c, half_c + half_l.max())
    return ci, li


def _ball_pairs(points: np.ndarray, centres: np.ndarray, radii: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Index pairs (centre, point) with ``|point - centre| <= radius`` of the centre (k-d tree over ``points``)."""
    near = cKDTree(points).query_ball_point(centres, radii)
    counts = np.fromiter((len(x) for x in near), dtype=np.int64, count=len(centres))
    first = np.repeat(np.arange(len(centres)), counts)
    second = np.fromiter((j for x in near for j in x), dtype=np.int64, count=int(counts.sum()))
    return first, second


def insertion_candidates(tissue: Tissue, params: PlasticityParams, edges: np.ndarray | None = None) -> np.ndarray:
    """Unlinked Delaunay neighbours closer than ``d_max`` (C, 2), ``i < j``.

    The candidates of eq ``link_insert`` (section "Plasticity"); in 2D
    without those crossing a link if ``reject_crossing``.
    ``params.neighbour_dims`` must be resolved.

    Parameters
    ----------
    tissue : Tissue
        The current state (positions in cell sizes).
    params : PlasticityParams
        Resolved parameters (:meth:`PlasticityParams.resolved`): ``d_max``,
        ``neighbour_dims``, ``reject_crossing``.
    edges : ndarray (E, 2) of int, optional
        Every Delaunay edge of ``tissue.positions`` (in ``neighbour_dims``), rows ``i < j``,
        unique, lexicographic, as ``delaunay_links(positions, inf, dims)`` returns them (e.g.
        kept across steps by :class:`equitissue.plasticity.neighbours.PlanarDelaunay`);
        default: triangulated here.

    Returns
    -------
    ndarray (C, 2) of int
        Candidate pairs, rows in lexicographic order.
    """
    dims = params.neighbour_dims or 3
    n = tissue.n_particles
    every = delaunay_links(tissue.positions, math.inf, dims=dims) if edges is None else edges
    close = np.linalg.norm(tissue.positions[every[:, 1]] - tissue.positions[every[:, 0]], axis=1) < params.d_max
    if not tissue.n_links or not close.any():
        return every[close]
    # ``every`` is sorted by pair key (lexicographic rows, i < j): mark the linked ones by bisection
    every_keys, link_keys = pair_keys(every, n), pair_keys(tissue.links, n)
    at = np.minimum(np.searchsorted(every_keys, link_keys), len(every_keys) - 1)
    linked = every_keys[at] == link_keys
    taken = np.zeros(len(every), dtype=bool)
    taken[at[linked]] = True
    pairs = every[close & ~taken]
    if dims == 2 and params.reject_crossing and len(pairs) and not linked.all():
        # Delaunay edges never cross each other: only links that are not
        # Delaunay edges can cross a candidate
        pairs = pairs[~_crossing(tissue.positions, pairs, tissue.links[~linked])]
    return pairs


def insertion_rates(tissue: Tissue, pairs: np.ndarray, params: PlasticityParams) -> tuple[np.ndarray, np.ndarray]:
    """Insertion rate of candidate pairs, ``B (1 - d/d_max)(1 - alpha + alpha (u.p)^2)``.

    Eqs ``link_insert``, ``link_insert2``; pairs at or beyond ``d_max`` get
    rate 0.

    Parameters
    ----------
    tissue : Tissue
        The current state (positions in cell sizes).
    pairs : ndarray (C, 2) of int
        Candidate pairs (:func:`insertion_candidates`).
    params : PlasticityParams
        ``insertion_rate`` (``B``), ``d_max``, ``alpha`` and ``polarity``.

    Returns
    -------
    rates, d : ndarray (C,)
        Rates (1/s) and the pair distances (cell sizes).
    """
    v = tissue.positions[pairs[:, 1]] - tissue.positions[pairs[:, 0]]
    d = np.linalg.norm(v, axis=1)
    rates = params.insertion_rate * np.clip(1.0 - d / params.d_max, 0.0, None)
    if params.alpha and len(pairs):
        rates = rates * (1.0 - params.alpha + params.alpha * _polar_factor(v / d[:, None], params.p))
    return rates, d


def advance_rest_lengths(ell: np.ndarray, tau: float, d0: float, C: float, sigma: float,
                         rng: np.random.Generator) -> np.ndarray:
    """Exact Ornstein-Uhlenbeck transition of eq ``linklength`` over time ``tau``.

    ``ell(t + tau) = d0 + (ell - d0) e^{-C tau} + s N(0, 1)`` with
    ``s^2 = sigma/(2C) (1 - e^{-2 C tau})`` (``sigma tau`` when ``C = 0``);
    noise intensity ``sigma`` (``<xi(t) xi(t')> = sigma delta(t - t')``).
    Draws ``len(ell)`` standard normals from ``rng``; the result is clipped at 0.

    Parameters
    ----------
    ell : ndarray (L,)
        Rest lengths now, in cell sizes.
    tau : float
        Elapsed time, in s (``1/B = 1 s``).
    d0 : float
        Target rest length, in cell sizes.
    C : float
        Relaxation rate of eq ``linklength``, 1/s (>= 0).
    sigma : float
        Noise intensity, cell sizes^2 per s.
    rng : numpy.random.Generator
        Random source (advanced by ``len(ell)`` normals).

    Returns
    -------
    ndarray (L,)
        The rest lengths after ``tau``, in cell sizes, >= 0.
    """
    if C > 0:
        decay = math.exp(-C * tau)
        var = sigma / (2.0 * C) * -math.expm1(-2.0 * C * tau)
    else:
        decay, var = 1.0, sigma * tau
    noise = rng.standard_normal(len(ell))
    return np.maximum(d0 + (ell - d0) * decay + math.sqrt(var) * noise, 0.0)


@dataclass(frozen=True, eq=False)
class Rates:
    """The rate of every possible event of one Gillespie step.

    Events are numbered removals first (link order), then insertions
    (candidate order), as in :attr:`every`.

    Attributes
    ----------
    links : ndarray (L, 2) of int
        The links the removal rates refer to.
    removal : ndarray (L,)
        Removal rate of each link (eqs ``link_removal``, ``link_removal2``), 1/s.
    force : ndarray (L,)
        The Bell forces ``F_l`` used, in ``F0 = k3 d0``.
    candidates : ndarray (C, 2) of int
        Pairs that may be linked (:func:`insertion_candidates`).
    insertion : ndarray (C,)
        Their insertion rates (eqs ``link_insert``, ``link_insert2``), 1/s.
    distance : ndarray (C,)
        Their distances, in cell sizes.
    every : ndarray (L + C,)
        All rates, removals then insertions, 1/s (derived).
    total : float
        ``every.sum()``, the total rate ``R`` of the Gillespie draw, 1/s (derived).
    """

    links: np.ndarray
    removal: np.ndarray
    force: np.ndarray
    candidates: np.ndarray
    insertion: np.ndarray
    distance: np.ndarray
    every: np.ndarray = field(init=False, repr=False)
    total: float = field(init=False)

    def __post_init__(self) -> None:
        every = np.concatenate([self.removal, self.insertion])
        object.__setattr__(self, "every", every)
        object.__setattr__(self, "total", float(every.sum()))


def step_rates(tissue: Tissue, params: PlasticityParams) -> Rates:
    """Every removal and insertion rate of the state ``tissue``.

    Parameters
    ----------
    tissue : Tissue
        The current equilibrium (positions in cell sizes).
    params : PlasticityParams
        Resolved parameters (:meth:`PlasticityParams.resolved`).

    Returns
    -------
    Rates
        Removal rates and Bell forces per link, insertion candidates with
        their rates and distances.
    """
    removal, force = removal_rates(tissue, params)
    candidates = insertion_candidates(tissue, params)
    insertion, distance = insertion_rates(tissue, candidates, params)
    return Rates(tissue.links, removal, force, candidates, insertion, distance)
