"""Tissue plasticity: Gillespie link removal and insertion, each event
followed by Newton re-equilibration (paper, section "Plasticity").

Usage::

    import equitissue as et
    from equitissue.plasticity import Plasticity, PlasticityParams
    from equitissue.plasticity.observers import Observers

    run = Plasticity(PlasticityParams()).run(tissue, loads, until=100.0, seed=1,
                                             observe=Observers(interval=1.0),
                                             checkpoint="out/ckpt.npz", out="out")
    run.samples["group_force"]            # reactions on the clamps (Fig. 5)
    Plasticity.resume("out/ckpt.npz")     # after a crash: continues bit for bit

The model
---------
* Removal of link ``l`` at rate ``A exp(F_l / F*_l) (1 - alpha (u_l.p)^2)``
  (eqs ``link_removal``, ``link_removal2``), ``F*_l`` per link.
* Insertion between every unlinked pair of Delaunay (Voronoi) neighbours
  closer than ``d_max`` at rate ``B (1 - d/d_max) (1 - alpha + alpha (u.p)^2)``
  (eqs ``link_insert``, ``link_insert2``). New links are stress free
  (:meth:`Tissue.add_links`). Neighbours are found by
  :func:`equitissue.build.delaunay_links` in the plane for sheets.
* Gillespie: the waiting time is exponential with the total rate ``R``,
  ``P(tau) = R exp(-R tau)`` (the paper's formula is misprinted), the event
  is drawn with probability proportional to its rate.
* Rest lengths follow eq ``linklength``, ``d ell/dt = C (d0 - ell) + xi``, an
  Ornstein-Uhlenbeck process, advanced exactly over each waiting time tau:
  ``ell <- d0 + (ell - d0) e^{-C tau} + sqrt(sigma/(2C) (1 - e^{-2C tau})) N(0,1)``
  (clipped at 0). Noise convention: ``<xi(t) xi(t')> = sigma delta(t - t')``,
  i.e. ``sigma`` is the paper's "variance" read as the noise intensity; the
  stationary spread of ``ell`` is ``sqrt(sigma / (2C))``.
* After every event (and every capped wait), mechanical equilibrium is
  found by Newton (:func:`equitissue.equilibrate`) warm started from the
  previous one, with a :class:`~equitissue.Workspace` whose sparsity
  pattern holds the links and all Delaunay pairs closer than
  ``d_max (1 + pattern_margin)``; it is rebuilt only when an inserted pair is
  not in it. The workspace also keeps the last CHOLMOD factorisation
  (``reuse_factor``): Newton's first steps after an event are chord steps
  with it, corrected exactly for the changed link by the Woodbury identity
  (:mod:`equitissue.reuse`), and it refactorises only when a step fails to
  cut the residual tenfold (about one event in six at N = 1100). The
  convergence test (``tol``, checked again with the paper-form forces) is
  the same either way. A step whose re-equilibration fails stops the run with
  :class:`PlasticityError` after writing a checkpoint of the last good state.

Defaults (:class:`PlasticityParams`; time unit ``1/B = 1 s``)
----------------------------------------------------------------
From the paper: ``B = 1``, ``A = B/60`` (``B/A = 60 s``), ``C = B/60``
(``B/C = 60 s``), ``d_max = 2``, ``F* = F0/3`` (the tissue's default
``f_star``), ``d0`` = mean rest length at the start of the run. Not fixed by
the paper, chosen here:

* ``k1``, ``k2``, ``k3`` of new links: the tissue's ``link_defaults``, i.e.
  those it was built with (``random_sheet``: ``k1 = k2 = 0.01 k3``, the
  paper's example of a columnar epithelium, aspect ratio 1:3; the paper
  does not state them for its plasticity runs; ``k3 = 1``).

* ``sigma = 2 C (0.05 d0)^2``: stationary rest-length spread 5% of ``d0``
  (the reference code's noise gives 4.6%).
* ``alpha = 0`` (isotropic), ``p = e_x``.
* ``force_rule = "axial"``: ``F_l = k3 (d - ell)``, signed, so compressed
  links live longer than unloaded ones, smoothly. Options: ``"magnitude"``
  (``|F_A|``, the link's whole force incl. the shear from bending) and
  ``"reference"`` (the authors' code: ``|F_A|``, compressed links, ``d <
  ell``, never removed).
* ``max_wait = 1.0``: the reference code's cap; a drawn wait longer than it
  is cut, no event happens, the rest lengths advance by ``max_wait`` and the
  rates are recomputed (exact, by memorylessness, for fixed rates; it tracks
  rates that drift between events). ``None`` disables it.
* ``reject_crossing = True``: in 2D a candidate that would cross an existing
  link is not a candidate (reference code). Crossing links that arise by
  deformation are not removed (the reference code removes them).
* ``hardening = 10``: ``F*`` multiplier of links touching ``hardened``
  particles (creep study: "more stable links").
* ``tol = 1e-9`` (force units) and ``max_iter = 50`` for Newton.
* ``remove_rigid_motion = True``: the equilibrium of a part free to move is
  defined only up to a rigid motion (Newton pins its zero modes somewhere),
  so each step's rigid translation of every connected component without
  anchors or fixed translations is removed, and also its rigid rotation if
  it carries no external force or torque: the gauge of the paper's
  overdamped relaxation, under which internal forces move neither the
  centroid nor, to first order, the orientation (``sum dr = 0``,
  ``sum (r - rbar) x dr + sum dtheta = 0``). Without it a free sheet drifts
  by a random walk that dominates sampled velocities (Fig. 8).

Reproducibility
---------------
One ``numpy.random.Generator`` (PCG64, ``seed``) drives everything, in a fixed
order per step: wait, event choice, rest-length noise. Same seed, same
trajectory bit for bit. A checkpoint holds the whole state (tissue, loads,
generator state, time, counters, recorded samples and events, and the
Workspace's ``pattern_links`` and its kept factorisation's matrix and link
set (:meth:`FactorMemory.state <equitissue.reuse.FactorMemory.state>`), so a
resumed run builds the same sparsity pattern, the same CHOLMOD ordering, the
same factor and so the same rounding). Dense BLAS
inside CHOLMOD (and numpy) is threaded by OpenBLAS, and OpenBLAS with 2
threads gives different bits than with 1 (measured: studies/RESULTS.md, "Plasticity"),
so a run pins every loaded OpenBLAS to ``blas_threads`` threads (default 1,
stored in the checkpoint and used again on resume) and restores the previous
count afterwards. With another BLAS, set its thread count yourself (e.g.
``MKL_NUM_THREADS=1``) before starting Python.
"""

from __future__ import annotations

import ctypes
import json
import math
import time
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.sparse.linalg import ArpackError, eigsh
from scipy.spatial import cKDTree

from ..build import delaunay_links
from ..errors import EquitissueError, NoEquilibriumError
from ..io.checkpoint import load_checkpoint, save_checkpoint
from ..io.progress import progress
from ..loads import Loads
from ..mechanics.geometry import expmap
from ..mechanics.paper_form import energy, link_forces
from ..solvers.equilibrate import equilibrate, stiffness_matrix
from ..solvers.newton import Workspace
from ..tissue import Tissue
from .observers import Observers, Recorder

__all__ = [
    "FORCE_RULES",
    "PlasticRun",
    "Plasticity",
    "PlasticityError",
    "PlasticityParams",
    "advance_rest_lengths",
    "negative_curvature_step",
    "pinned_blas_threads",
    "bell_force",
    "insertion_candidates",
    "insertion_rates",
    "removal_rates",
    "remove_rigid_motion",
]

FORCE_RULES = ("axial", "magnitude", "reference")
_FORMAT = 1
_EXP_CAP = 700.0
_ESCAPES = 6  # negative-curvature steps tried before continuation  # exp() argument cap (float64 overflows at 709.8)
_TISSUE_FIELDS = ("positions", "orientations", "links", "t0", "n0", "rest_length", "k1", "k2", "k3", "f_star")
_LOADS_FIELDS = ("forces", "torques", "anchor_stiffness", "anchor_points", "free_translation", "free_rotation")


class PlasticityError(EquitissueError):
    """A plasticity run stopped because a re-equilibration failed.

    Also raised by :meth:`Plasticity.run` when the initial state has no
    equilibrium under the loads (then ``checkpoint`` and ``result`` are None).

    Parameters
    ----------
    message : str
        What failed and why.
    time : float
        Time of the last good state (s, ``1/B = 1 s``).
    event : int
        Events done before the failing step.
    checkpoint : Path or None
        Checkpoint of the last good state.
    result : PlasticRun or None
        Everything recorded up to the last good state.

    Attributes
    ----------
    time : float
        Time of the last good state.
    event : int
        Events done before the failing step.
    checkpoint : Path or None
        Checkpoint of the last good state (None if the run had no checkpoint path).
    result : PlasticRun
        Everything recorded up to the last good state.
    """

    def __init__(self, message: str, time: float, event: int, checkpoint: Path | None,
                 result: PlasticRun) -> None:
        super().__init__(message)
        self.time = time
        self.event = event
        self.checkpoint = checkpoint
        self.result = result


@dataclass(frozen=True)
class PlasticityParams:
    """Parameters of the plasticity rules (module docstring for the defaults).

    Parameters
    ----------
    removal_rate : float
        ``A`` of eq ``link_removal`` (1/s, time unit ``1/B = 1 s``); paper
        ``B/A = 60 s``.
    insertion_rate : float
        ``B`` of eq ``link_insert`` (1/s); sets the time unit ``1/B = 1 s``.
    relaxation_rate : float
        ``C`` of eq ``linklength`` (1/s); paper ``B/C = 60 s``.
    d_max : float
        Largest distance of a new link, in cell sizes (paper: 2).
    d0 : float or None
        Target rest length of eq ``linklength``, in cell sizes; None = mean
        rest length at the start.
    sigma : float or None
        Noise intensity of eq ``linklength`` (length^2/s, i.e. ``d0^2`` per
        second); None = ``2 C (0.05 d0)^2``.
    f_star : float or None
        Bell force ``F*`` of every link, in ``F0 = k3 d0``; None keeps the
        tissue's per-link ``f_star`` (default ``F0/3``) and gives new links
        ``link_defaults["f_star"]``.
    alpha : float
        Anisotropy of eqs ``link_insert2``, ``link_removal2``, in [0, 1].
    polarity : tuple of 3 floats
        Direction ``p`` (normalised).
    force_rule : {"axial", "magnitude", "reference"}
        ``F_l`` in Bell's rule.
    max_wait : float or None
        Cap on the waiting time, in s (reference code: 1).
    reject_crossing : bool
        In 2D, drop candidates that cross an existing link.
    neighbour_dims : {None, 2, 3}
        Delaunay in the plane (2) or in 3D; None = 2 if all z are equal at the start.
    hardening : float
        ``F*`` multiplier of links touching hardened particles.
    tol, max_iter :
        Newton tolerance (max |F_i|, |M_i|, in ``F0`` and ``F0 d0``) and
        iteration cap.
    pattern_margin : float
        The Workspace pattern holds Delaunay pairs closer than ``d_max (1 + margin)``.
    linear_solver : str
        Passed to :func:`equitissue.equilibrate`.
    remove_rigid_motion : bool
        Fix the rigid-body gauge of free parts (:func:`remove_rigid_motion`).
    reuse_factor : bool
        Re-equilibrate with chord steps from the last factorisation, corrected
        for the changed link (:mod:`equitissue.reuse`), refactorising only when
        they stop contracting; kept in checkpoints.

    Raises
    ------
    ValueError
        Unknown ``force_rule``, ``alpha`` outside [0, 1], a negative rate,
        a non-positive ``max_wait`` or ``neighbour_dims`` not None, 2 or 3.
    """

    removal_rate: float = 1.0 / 60.0
    insertion_rate: float = 1.0
    relaxation_rate: float = 1.0 / 60.0
    d_max: float = 2.0
    d0: float | None = None
    sigma: float | None = None
    f_star: float | None = None
    alpha: float = 0.0
    polarity: tuple[float, float, float] = (1.0, 0.0, 0.0)
    force_rule: str = "axial"
    max_wait: float | None = 1.0
    reject_crossing: bool = True
    neighbour_dims: int | None = None
    hardening: float = 10.0
    tol: float = 1e-9
    max_iter: int = 50
    pattern_margin: float = 0.25
    linear_solver: str = "auto"
    remove_rigid_motion: bool = True
    reuse_factor: bool = True

    def __post_init__(self) -> None:
        if self.force_rule not in FORCE_RULES:
            raise ValueError(f"force_rule must be one of {FORCE_RULES}, not {self.force_rule!r}")
        if not 0.0 <= self.alpha <= 1.0:
            raise ValueError(f"alpha must be in [0, 1], got {self.alpha}")
        for name in ("removal_rate", "insertion_rate", "relaxation_rate"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be non-negative")
        if self.max_wait is not None and not self.max_wait > 0:
            raise ValueError(f"max_wait must be positive or None, got {self.max_wait}")
        if self.neighbour_dims not in (None, 2, 3):
            raise ValueError(f"neighbour_dims must be None, 2 or 3, got {self.neighbour_dims}")
        object.__setattr__(self, "polarity", tuple(float(x) for x in self.polarity))

    @property
    def p(self) -> np.ndarray:
        """Unit polarity vector ``p`` of eqs ``link_insert2``, ``link_removal2``."""
        v = np.asarray(self.polarity, dtype=float)
        return v / np.linalg.norm(v)

    def resolved(self, tissue: Tissue) -> PlasticityParams:
        """A copy with ``d0``, ``sigma`` and ``neighbour_dims`` filled in from ``tissue``.

        Parameters
        ----------
        tissue : Tissue
            The run's initial state: ``d0`` defaults to its mean rest length
            (cell sizes), ``sigma`` to ``2 C (0.05 d0)^2``, ``neighbour_dims``
            to 2 if all its z are equal, else 3.

        Returns
        -------
        PlasticityParams
            A new, fully resolved parameter set (explicit values are kept).
        """
        d0 = float(tissue.rest_length.mean()) if self.d0 is None else float(self.d0)
        sigma = 2.0 * self.relaxation_rate * (0.05 * d0) ** 2 if self.sigma is None else float(self.sigma)
        dims = self.neighbour_dims
        if dims is None:
            dims = 2 if np.ptp(tissue.positions[:, 2]) == 0.0 else 3
        return replace(self, d0=d0, sigma=sigma, neighbour_dims=dims)

    def to_json(self) -> dict:
        """The parameters as a JSON-serialisable dict (inverse of :meth:`from_json`).

        Returns
        -------
        dict
            One entry per field, ``polarity`` as a list-like tuple.
        """
        return asdict(self)

    @classmethod
    def from_json(cls, data: dict) -> PlasticityParams:
        """Rebuild parameters from :meth:`to_json` output.

        Parameters
        ----------
        data : dict
            One entry per field.

        Returns
        -------
        PlasticityParams

        Raises
        ------
        ValueError
            An invalid value (as for the constructor).
        """
        data = dict(data)
        data["polarity"] = tuple(data["polarity"])
        return cls(**data)


# ----------------------------------------------------------------------------
# Rates (pure functions)
# ----------------------------------------------------------------------------
def bell_force(tissue: Tissue, rule: str = "axial") -> tuple[np.ndarray, np.ndarray]:
    """The force ``F_l`` of Bell's rule (eq ``link_removal``) for every link.

    Parameters
    ----------
    tissue : Tissue
        The current (equilibrium) state.
    rule : {"axial", "magnitude", "reference"}, default "axial"
        Which force (module docstring): the signed axial force, or the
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


def _keys(pairs: np.ndarray, n: int) -> np.ndarray:
    return np.minimum(pairs[:, 0], pairs[:, 1]) * np.int64(n) + np.maximum(pairs[:, 0], pairs[:, 1])


def _crossing(positions: np.ndarray, cand: np.ndarray, links: np.ndarray) -> np.ndarray:
    """Which candidate segments (C, 2) properly cross a link segment (2D, x-y)."""
    out = np.zeros(len(cand), dtype=bool)
    if not len(cand) or not len(links):
        return out
    xy = positions[:, :2]
    mid_l = 0.5 * (xy[links[:, 0]] + xy[links[:, 1]])
    half_l = 0.5 * np.linalg.norm(xy[links[:, 1]] - xy[links[:, 0]], axis=1)
    mid_c = 0.5 * (xy[cand[:, 0]] + xy[cand[:, 1]])
    half_c = 0.5 * np.linalg.norm(xy[cand[:, 1]] - xy[cand[:, 0]], axis=1)
    near = cKDTree(mid_l).query_ball_point(mid_c, half_c + half_l.max())
    counts = np.fromiter((len(x) for x in near), dtype=np.int64, count=len(cand))
    if not counts.sum():
        return out
    ci = np.repeat(np.arange(len(cand)), counts)
    li = np.fromiter((j for x in near for j in x), dtype=np.int64, count=int(counts.sum()))
    P1, P2 = cand[ci, 0], cand[ci, 1]
    Q1, Q2 = links[li, 0], links[li, 1]
    shared = (P1 == Q1) | (P1 == Q2) | (P2 == Q1) | (P2 == Q2)

    def orient(a, b, c):
        return np.sign((xy[b, 0] - xy[a, 0]) * (xy[c, 1] - xy[a, 1]) - (xy[b, 1] - xy[a, 1]) * (xy[c, 0] - xy[a, 0]))

    cross = (orient(P1, P2, Q1) * orient(P1, P2, Q2) < 0) & (orient(Q1, Q2, P1) * orient(Q1, Q2, P2) < 0)
    out[ci[cross & ~shared]] = True
    return out


def insertion_candidates(tissue: Tissue, params: PlasticityParams) -> np.ndarray:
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

    Returns
    -------
    ndarray (C, 2) of int
        Candidate pairs, rows in lexicographic order.
    """
    dims = params.neighbour_dims or 3
    n = tissue.n_particles
    every = delaunay_links(tissue.positions, math.inf, dims=dims)
    pairs = every[np.linalg.norm(tissue.positions[every[:, 1]] - tissue.positions[every[:, 0]], axis=1)
                  < params.d_max]
    if not tissue.n_links or not len(pairs):
        return pairs
    linked = np.isin(_keys(tissue.links, n), _keys(every, n))
    pairs = pairs[~np.isin(_keys(pairs, n), _keys(tissue.links[linked], n))]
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


# ----------------------------------------------------------------------------
# Result
# ----------------------------------------------------------------------------
@dataclass
class PlasticRun:
    """Outcome of :meth:`Plasticity.run` (file formats: :mod:`equitissue.plasticity.observers`).

    Attributes
    ----------
    tissue : Tissue
        Final state (an equilibrium).
    loads : Loads
        The loads the run was held under.
    time : float
        Final time (s, ``1/B = 1 s``).
    n_events, n_steps : int
        Link events, and steps including capped waits and the final advance.
    reason : str
        ``"events"``, ``"until"`` or ``"no_events"`` (total rate 0, no cap).
    samples, events : dict of ndarray
        Observer samples and the event log.
    params : PlasticityParams
        Resolved parameters (``d0``, ``sigma`` filled in).
    observers : Observers
        What was recorded.
    seed : int
        Seed of the PCG64 generator.
    stats : dict
        Wall time, events per second, Newton iterations and factorisations
        per step, pattern rebuilds, CHOLMOD symbolic analyses.
    """

    tissue: Tissue
    loads: Loads
    time: float
    n_events: int
    n_steps: int
    reason: str
    samples: dict
    events: dict
    params: PlasticityParams
    observers: Observers
    seed: int
    stats: dict = field(default_factory=dict)

    def save(self, directory: str | Path) -> Path:
        """Write ``samples.npz``, ``events.npz``, ``tissue.npz`` (final state) and ``run.json``.

        Parameters
        ----------
        directory : path
            Output directory (created if needed; files are overwritten).

        Returns
        -------
        pathlib.Path
            ``directory``.
        """
        d = Path(directory)
        d.mkdir(parents=True, exist_ok=True)
        np.savez(d / "samples.npz", **self.samples)
        np.savez(d / "events.npz", **self.events)
        np.savez(d / "tissue.npz", **{k: getattr(self.tissue, k) for k in _TISSUE_FIELDS})
        info = {"params": self.params.to_json(), "observers": self.observers.to_json(), "seed": self.seed,
                "time": self.time, "n_events": self.n_events, "n_steps": self.n_steps,
                "reason": self.reason, "stats": self.stats}
        (d / "run.json").write_text(json.dumps(info, indent=1, default=float))
        return d


# ----------------------------------------------------------------------------
# The run
# ----------------------------------------------------------------------------
class Plasticity:
    """The plasticity event layer (module docstring).

    Parameters
    ----------
    params : PlasticityParams, optional
        Defaults follow the paper's section "Plasticity".
    """

    def __init__(self, params: PlasticityParams | None = None) -> None:
        self.params = PlasticityParams() if params is None else params

    def run(self, tissue: Tissue, loads: Loads | None = None, *, events: int | None = None,
            until: float | None = None, seed: int = 0, hardened=None, observe: Observers | None = None,
            checkpoint: str | Path | None = None, checkpoint_every: int = 1000,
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
            Where :meth:`PlasticRun.save` writes the results at the end.
        blas_threads : int or None
            OpenBLAS threads during the run (1: bit-reproducible everywhere;
            None: leave the process setting).
        progress : bool or None
            False: no progress bar. Otherwise a tqdm bar (events or simulated
            time, events so far, steps per second) when standard error is a
            terminal and ``EQUITISSUE_QUIET`` is unset (:mod:`equitissue.progress`).

        Returns
        -------
        PlasticRun
            Final state, samples, event log and statistics.

        Raises
        ------
        PlasticityError
            A re-equilibration failed (incl. no equilibrium, e.g. a ruptured
            loaded sample); the last good state is checkpointed. Also if the
            initial state has no equilibrium under ``loads``.
        ValueError
            Neither ``events`` nor ``until`` given, or the tissue has per-link
            ``k1``, ``k2``, ``k3`` (or ``f_star`` without ``params.f_star``),
            leaving new links without parameters.
        InvalidTissueError, InvalidLoadsError
            Malformed input.
        """
        if events is None and until is None:
            raise ValueError("give events= and/or until=")
        with pinned_blas_threads(blas_threads):
            engine = _Engine.start(self.params, tissue, loads, seed, hardened, observe or Observers())
            engine.blas_threads = blas_threads
            return engine.loop(events, until, checkpoint, checkpoint_every, checkpoint_seconds, out, progress)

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
        engine, meta = _Engine.from_checkpoint(checkpoint)
        targets = meta["targets"]
        with pinned_blas_threads(engine.blas_threads):
            return engine.loop(targets["events"] if events is None else events,
                               targets["until"] if until is None else until, checkpoint,
                               targets["checkpoint_every"] if checkpoint_every is None else checkpoint_every,
                               targets["checkpoint_seconds"] if checkpoint_seconds is None else checkpoint_seconds,
                               targets["out"] if out is None else out, progress)


_SET_THREADS = ("openblas_set_num_threads", "scipy_openblas_set_num_threads64_",
                "scipy_openblas_set_num_threads", "openblas_set_num_threads64_")


def _openblas_handles() -> list[tuple[object, object]]:
    """``(set, get)`` thread-count functions of every OpenBLAS loaded in this process."""
    try:
        with open("/proc/self/maps") as fh:
            paths = sorted({line.split()[-1] for line in fh if "blas" in line.lower() and "/" in line})
    except OSError:  # pragma: no cover - not Linux
        return []
    out = []
    for path in paths:
        try:
            lib = ctypes.CDLL(path)
        except OSError:  # pragma: no cover
            continue
        for name in _SET_THREADS:
            if hasattr(lib, name) and hasattr(lib, name.replace("set", "get")):
                setter, getter = getattr(lib, name), getattr(lib, name.replace("set", "get"))
                setter.argtypes, getter.restype = [ctypes.c_int], ctypes.c_int
                out.append((setter, getter))
                break
    return out


@contextmanager
def pinned_blas_threads(n: int | None):
    """Pin every loaded OpenBLAS to ``n`` threads inside the block (None: leave as is).

    Multithreaded OpenBLAS changes the rounding of CHOLMOD's dense kernels,
    so bit-reproducible runs need a fixed count (module docstring).

    Parameters
    ----------
    n : int or None
        Thread count inside the block; the previous counts are restored on
        exit. None does nothing.

    Returns
    -------
    contextmanager
        Use as ``with pinned_blas_threads(1): ...``.
    """
    if n is None:
        yield
        return
    handles = _openblas_handles()
    before = [get() for _, get in handles]
    for setter, _ in handles:
        setter(int(n))
    try:
        yield
    finally:
        for (setter, _), k in zip(handles, before, strict=True):
            setter(k)


def _hardened_mask(hardened, n: int) -> np.ndarray:
    mask = np.zeros(n, dtype=bool)
    if hardened is not None:
        h = np.asarray(hardened)
        mask[np.flatnonzero(h) if h.dtype == bool else h.astype(np.int64)] = True
    return mask


def negative_curvature_step(tissue: Tissue, loads: Loads | None, size: float = 0.1) -> Tissue | None:
    """Move off a saddle of ``Pi`` along the lowest-eigenvalue mode of the stiffness matrix.

    A step along the eigenvector of the lowest (negative) eigenvalue of the
    stiffness matrix, signed and sized (largest particle displacement
    ``size``, else ``size/3``, ``3 size``) to lower ``Pi``.

    Newton stalls next to a saddle (a compressed chain about to buckle: the
    exact Hessian is indefinite, the PSD-projected one hides the unstable
    direction). Deterministic (Lanczos from a fixed start vector). Returns the
    moved tissue, or None when the Hessian has no negative eigenvalue or no
    step lowers ``Pi``.

    Parameters
    ----------
    tissue : Tissue
        The stalled state (not modified).
    loads : Loads or None
        The loads (constraints remove unknowns; forces and anchors enter ``Pi``).
    size : float, default 0.1
        Largest particle displacement of the first trial step, in cell sizes.

    Returns
    -------
    Tissue or None
        The moved tissue with lower ``Pi``, or None.
    """
    K, free = stiffness_matrix(tissue, loads)
    n = K.shape[0]
    if n < 2:
        return None
    try:
        lam, vec = eigsh(K, k=1, which="SA", v0=np.full(n, 1.0 / math.sqrt(n)), tol=1e-8,
                         maxiter=max(1000, 20 * n))
    except ArpackError:
        return None
    scale = float(np.abs(K.diagonal()).mean())
    if lam[0] >= -1e-9 * scale:
        return None
    b = free.shape[1]
    blocks = np.zeros(free.size)
    blocks[free.ravel()] = vec[:, 0]
    blocks = blocks.reshape(-1, b)
    pos, rot = (np.array([0, 1]), np.array([2])) if b == 3 else (np.arange(3), np.arange(3))
    dr = np.zeros((len(blocks), 3))
    dr[:, pos] = blocks[:, : len(pos)]
    dth = np.zeros((len(blocks), 3))
    dth[:, rot] = blocks[:, len(pos):]
    unit = max(float(np.linalg.norm(dr, axis=1).max()), 1e-300)
    base = energy(tissue, loads)
    best, best_e = None, base
    for amp in (size, size / 3.0, 3.0 * size):
        for sign in (1.0, -1.0):
            a = sign * amp / unit
            trial = tissue.copy()
            trial.positions = tissue.positions + a * dr
            trial.orientations = expmap(a * dth) @ tissue.orientations
            e = energy(trial, loads)
            if e < best_e:
                best, best_e = trial, e
        if best is not None:
            return best
    return None


def remove_rigid_motion(before: Tissue, after: Tissue, loads: Loads) -> Tissue:
    """``after`` with the rigid part of its displacement from ``before`` removed.

    Applied on every connected component free to move (module docstring,
    defaults).

    A component with an anchor or a fixed translation is left alone; one
    carrying external forces or torques loses its mean translation only
    (its rotations are stiffened by the loads); an unloaded one also loses
    the rotation ``omega`` solving ``sum (r - rbar) x dr + sum dtheta =
    (sum |rho|^2 I - rho rho^T + n I) omega`` (``rho = r - rbar``), applied as
    an exact rigid rotation about the centroid. Rigid motions keep a free
    component in equilibrium, so the result is the same equilibrium.

    Parameters
    ----------
    before : Tissue
        The previous equilibrium (same particles).
    after : Tissue
        The new equilibrium (not modified); its links define the components.
    loads : Loads
        Anchors and fixed translations hold a component; forces, torques and
        locked rotations keep its rotation.

    Returns
    -------
    Tissue
        A copy of ``after`` in the gauge of the overdamped relaxation
        (positions in cell sizes).
    """
    n = after.n_particles
    graph = coo_matrix((np.ones(after.n_links), (after.links[:, 0], after.links[:, 1])), shape=(n, n))
    n_comp, label = connected_components(graph, directed=False)
    held = (loads.anchor_stiffness > 0) | ~loads.free_translation.all(axis=1)
    loaded = np.any(loads.forces != 0, axis=1) | np.any(loads.torques != 0, axis=1)
    locked = ~loads.free_rotation.all(axis=1)
    comp_held = np.bincount(label, held, n_comp) > 0
    comp_loaded = np.bincount(label, loaded | locked, n_comp) > 0
    out = after.copy()
    planar = np.ptp(after.positions[:, 2]) == 0.0 and np.ptp(before.positions[:, 2]) == 0.0
    for c in np.flatnonzero(~comp_held):
        idx = np.flatnonzero(label == c)
        dr = after.positions[idx] - before.positions[idx]
        shift = dr.mean(axis=0)
        pos = after.positions[idx] - shift
        if not comp_loaded[c] and len(idx) > 1:
            centre = pos.mean(axis=0)
            rho = pos - centre
            dtheta = _rotation_vectors(after.orientations[idx] @ np.swapaxes(before.orientations[idx], 1, 2))
            moment = np.cross(rho, dr - shift).sum(axis=0) + dtheta.sum(axis=0)
            inertia = (np.einsum("ij,ij->", rho, rho) + len(idx)) * np.eye(3) - rho.T @ rho
            omega = np.linalg.solve(inertia, moment)
            if planar:
                omega[:2] = 0.0
            undo = expmap(-omega)
            pos = centre + rho @ undo.T
            out.orientations[idx] = undo @ after.orientations[idx]
        out.positions[idx] = pos
    return out


def _rotation_vectors(R: np.ndarray) -> np.ndarray:
    """Rotation vectors of (near-identity) rotation matrices (K, 3, 3), first order."""
    return 0.5 * np.stack([R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]], axis=1)


class _Engine:
    """Mutable state of one run and the event loop."""

    # ------------------------------------------------------------ creation
    @classmethod
    def start(cls, params, tissue, loads, seed, hardened, observe) -> _Engine:
        self = object.__new__(cls)
        tissue = tissue.copy()
        tissue.validate()
        self.loads = Loads(tissue) if loads is None else loads.copy()
        self.loads.check(tissue)
        for name in ("k1", "k2", "k3"):
            if tissue.link_defaults.get(name) is None:
                raise ValueError(f"tissue has per-link {name}: new links need a default (tissue.link_defaults)")
        self.params = params.resolved(tissue)
        self.hardened = _hardened_mask(hardened, tissue.n_particles)
        self.base_f_star = params.f_star if params.f_star is not None else tissue.link_defaults.get("f_star")
        if self.base_f_star is None:
            raise ValueError("tissue has per-link f_star: set PlasticityParams.f_star for new links")
        if params.f_star is not None:
            tissue.f_star = np.full(tissue.n_links, float(params.f_star))
        tissue.f_star = tissue.f_star * np.where(self.hardened[tissue.links].any(axis=1), params.hardening, 1.0)
        self.seed = int(seed)
        self.rng = np.random.Generator(np.random.PCG64(self.seed))
        self.time, self.n_events, self.n_steps = 0.0, 0, 0
        self.counters = dict(newton_iterations=0, factorizations=0, pattern_rebuilds=0, symbolic_analyses=0,
                             equilibrate_wall=0.0, rates_wall=0.0, wall_before=0.0)
        self.pattern = self._new_pattern(tissue)
        self.ws = self._workspace()
        self._iterations = self._factorizations = 0
        self._wall = 0.0
        eq = self._solve(tissue)
        if eq is None or not eq.converged:
            why = "no equilibrium" if eq is None else eq.message
            raise PlasticityError(f"the initial state has no equilibrium under the loads: {why}", 0.0, 0, None,
                                  None)
        self._commit(eq)
        self.recorder = Recorder(observe, self.tissue, self.loads)
        return self

    @classmethod
    def from_checkpoint(cls, path) -> tuple[_Engine, dict]:
        arrays, meta = load_checkpoint(path)
        if meta.get("format") != _FORMAT:
            raise ValueError(f"checkpoint format {meta.get('format')} is not {_FORMAT}")
        self = object.__new__(cls)
        t = object.__new__(Tissue)
        for k in _TISSUE_FIELDS:
            setattr(t, k, arrays[f"tissue_{k}"])
        t.normal_rule = meta["normal_rule"]
        t.link_defaults = meta["link_defaults"]
        loads = object.__new__(Loads)
        loads.n_particles = t.n_particles
        for k in _LOADS_FIELDS:
            setattr(loads, k, arrays[f"loads_{k}"])
        self.tissue, self.loads = t, loads
        self.params = PlasticityParams.from_json(meta["params"])
        self.hardened = arrays["hardened"]
        self.base_f_star = meta["base_f_star"]
        self.seed = meta["seed"]
        self.rng = np.random.Generator(np.random.PCG64())
        self.rng.bit_generator.state = meta["rng"]
        self.time, self.n_events, self.n_steps = meta["time"], meta["n_events"], meta["n_steps"]
        self.counters = meta["counters"]
        self.pattern = arrays["pattern"]
        self.pattern_keys = _keys(self.pattern, t.n_particles)
        self.ws = self._workspace()
        self.ws.memory.restore({k[3:]: v for k, v in arrays.items() if k.startswith("ws_")})
        self.reactions = arrays["reactions"]
        self.potential = meta["potential"]
        self.blas_threads = meta["blas_threads"]
        self.recorder = Recorder.from_state(Observers(**meta["observers"]), arrays)
        return self, meta

    # ------------------------------------------------------------ state I/O
    def _workspace(self) -> Workspace:
        return Workspace(pattern_links=self.pattern, reuse_factor=self.params.reuse_factor)

    def _checkpoint(self, path, targets: dict) -> Path:
        arrays = {f"tissue_{k}": getattr(self.tissue, k) for k in _TISSUE_FIELDS}
        arrays.update({f"loads_{k}": getattr(self.loads, k) for k in _LOADS_FIELDS})
        arrays.update(self.recorder.state_arrays())
        arrays.update(pattern=self.pattern, hardened=self.hardened, reactions=self.reactions)
        arrays.update({f"ws_{k}": v for k, v in self.ws.memory.state().items()})
        meta = dict(format=_FORMAT, params=self.params.to_json(), observers=self.recorder.config.to_json(),
                    rng=self.rng.bit_generator.state, time=self.time, n_events=self.n_events,
                    n_steps=self.n_steps, potential=self.potential, seed=self.seed, base_f_star=self.base_f_star,
                    normal_rule=self.tissue.normal_rule, link_defaults=self.tissue.link_defaults,
                    counters=self._counters_now(), targets=targets, blas_threads=self.blas_threads)
        return save_checkpoint(path, arrays, meta)

    def _counters_now(self) -> dict:
        c = dict(self.counters)
        c["symbolic_analyses"] += getattr(self.ws.solver, "analyses", 0)
        c["wall_before"] += time.perf_counter() - self._wall0 if hasattr(self, "_wall0") else 0.0
        return c

    def result(self, reason: str) -> PlasticRun:
        c = self._counters_now()
        steps = max(self.n_steps, 1)
        wall = c["wall_before"]
        stats = dict(wall_time=wall, events_per_second=self.n_events / wall if wall else float("nan"),
                     newton_iterations_per_step=c["newton_iterations"] / steps,
                     factorizations_per_step=c["factorizations"] / steps,
                     equilibrate_wall_per_step=c["equilibrate_wall"] / steps,
                     rates_wall_per_step=c["rates_wall"] / steps,
                     pattern_rebuilds=c["pattern_rebuilds"], symbolic_analyses=c["symbolic_analyses"],
                     pattern_links=len(self.pattern))
        return PlasticRun(tissue=self.tissue.copy(), loads=self.loads, time=self.time, n_events=self.n_events,
                          n_steps=self.n_steps, reason=reason, samples=self.recorder.sample_arrays(),
                          events=self.recorder.event_arrays(), params=self.params,
                          observers=self.recorder.config, seed=self.seed, stats=stats)

    # ------------------------------------------------------------ mechanics
    def _new_pattern(self, tissue: Tissue) -> np.ndarray:
        """Links plus Delaunay pairs closer than ``d_max (1 + margin)`` (i < j, sorted, unique)."""
        p = self.params
        near = delaunay_links(tissue.positions, p.d_max * (1.0 + p.pattern_margin), dims=p.neighbour_dims)
        own = np.sort(tissue.links, axis=1)
        both = np.concatenate([own, near]) if len(own) else near
        self.pattern_keys = np.unique(_keys(both, tissue.n_particles))
        n = np.int64(tissue.n_particles)
        return np.column_stack([self.pattern_keys // n, self.pattern_keys % n])

    def _ensure_pattern(self, tissue: Tissue, pair: np.ndarray) -> None:
        key = _keys(pair[None], tissue.n_particles)[0]
        at = np.searchsorted(self.pattern_keys, key)
        if at < len(self.pattern_keys) and self.pattern_keys[at] == key:
            return
        self.counters["symbolic_analyses"] += getattr(self.ws.solver, "analyses", 0)
        self.pattern = self._new_pattern(tissue)
        self.ws = self._workspace()
        self.counters["pattern_rebuilds"] += 1

    def _solve(self, tissue: Tissue):
        """Equilibrate ``tissue`` (warm start: its own positions); None if no equilibrium exists."""
        p = self.params
        t0 = time.perf_counter()
        try:
            eq = equilibrate(tissue, self.loads, tol=p.tol, max_iter=p.max_iter, linear_solver=p.linear_solver,
                             workspace=self.ws, validate=False)
        except NoEquilibriumError as exc:
            self._no_eq = str(exc)
            return None
        finally:
            dt = time.perf_counter() - t0
            self.counters["equilibrate_wall"] += dt
            self._wall += dt
        self.counters["newton_iterations"] += eq.iterations
        self.counters["factorizations"] += eq.stats.get("factorizations", 0)
        self._iterations += eq.iterations
        self._factorizations += eq.stats.get("factorizations", 0)
        return eq

    def _relax(self, work: Tissue, removed: int):
        """Re-equilibrate after a step: Newton from the previous equilibrium;
        if that stalls, up to ``_ESCAPES`` rounds of :func:`negative_curvature_step`
        and Newton; then continuation (:meth:`_continuation`). Returns
        ``(equilibrium or None, continuation substeps)``; ``removed`` is the
        index of a link to remove (-1: none; ``work`` still holds it)."""
        self._iterations = self._factorizations = 0
        self._wall = 0.0
        target = work.copy()
        if removed >= 0:
            target.remove_links([removed])
        eq = self._solve(target)
        if eq is None or eq.converged:
            return eq, 0
        for attempt in range(1, _ESCAPES + 1):
            moved = negative_curvature_step(eq.tissue, self.loads)
            if moved is None:
                break
            eq = self._solve(moved)
            if eq is None or eq.converged:
                return eq, attempt
        return self._continuation(work, removed)

    def _blend(self, work: Tissue, removed: int, s: float, state: Tissue) -> Tissue:
        """The tissue a fraction ``s`` of the way from the last equilibrium to
        the step's target: rest lengths ``ell_old + s (ell_new - ell_old)`` on
        the links that existed before, the removed link's stiffnesses scaled
        by ``1 - s``, at the particle state of ``state``."""
        t = work.copy()
        old = self.tissue.rest_length
        n_old = len(old)
        t.rest_length = t.rest_length.copy()
        t.rest_length[:n_old] = old + s * (work.rest_length[:n_old] - old)
        if removed >= 0:
            for name in ("k1", "k2", "k3"):
                value = getattr(t, name).copy()
                value[removed] *= 1.0 - s
                setattr(t, name, value)
        t.positions, t.orientations = state.positions, state.orientations
        return t

    def _continuation(self, work: Tissue, removed: int):
        """Reach the step's target by a path of equilibria (:meth:`_blend`),
        from ``s = 0`` (the last equilibrium) to ``s = 1``, with adaptive steps
        (start 1/4, halved on failure down to 1/256, doubled after success).
        Deterministic, so runs stay reproducible."""
        s, ds, state, substeps = 0.0, 0.25, self.tissue, 0
        while True:
            s1 = min(1.0, s + ds)
            trial = self._blend(work, removed, s1, state)
            if s1 == 1.0 and removed >= 0:
                trial.remove_links([removed])
            eq = self._solve(trial)
            substeps += 1
            if eq is None:
                return None, substeps
            if eq.converged:
                if s1 == 1.0:
                    return eq, substeps
                s, state, ds = s1, eq.tissue, min(2.0 * ds, 0.5)
            else:
                ds *= 0.5
                if ds < 1.0 / 256:
                    return eq, substeps

    def _commit(self, eq) -> None:
        if self.params.remove_rigid_motion and hasattr(self, "tissue"):
            eq.tissue = remove_rigid_motion(self.tissue, eq.tissue, self.loads)
        self.tissue = eq.tissue
        self.reactions = eq.reactions
        self.potential = float(eq.energy)

    # ------------------------------------------------------------ one step
    def _rates(self):
        t0 = time.perf_counter()
        rem, F = removal_rates(self.tissue, self.params)
        cand = insertion_candidates(self.tissue, self.params)
        ins, dist = insertion_rates(self.tissue, cand, self.params)
        self.counters["rates_wall"] += time.perf_counter() - t0
        return rem, F, cand, ins, dist

    def _step(self, until: float | None, path, targets) -> bool:
        """One Gillespie step; returns False when the run is over."""
        p, rng = self.params, self.rng
        saved = rng.bit_generator.state
        rem, F, cand, ins, dist = self._rates()
        rates = np.concatenate([rem, ins])
        total = float(rates.sum())
        wait = rng.standard_exponential() / total if total > 0 else math.inf
        kind = None
        if p.max_wait is not None and wait > p.max_wait:
            wait, kind = p.max_wait, 2
        if until is not None and self.time + wait >= until:
            wait, kind = until - self.time, 3
        if not math.isfinite(wait):
            return False
        work = self.tissue.copy()
        choice = rng.random() * total if kind is None else 0.0
        work.rest_length = advance_rest_lengths(work.rest_length, wait, p.d0, p.relaxation_rate, p.sigma, rng)
        a = b = removed = -1
        value = math.nan
        if kind is None:
            idx = min(int(np.searchsorted(np.cumsum(rates), choice, side="right")), len(rates) - 1)
            if idx < len(rem):
                kind, (a, b), value, removed = 0, work.links[idx], float(F[idx]), idx
            else:
                kind, (a, b), value = 1, cand[idx - len(rem)], float(dist[idx - len(rem)])
                self._ensure_pattern(work, np.array([a, b]))
                self._insert(work, a, b)
        t_new = until if kind == 3 else self.time + wait
        eq, substeps = self._relax(work, removed)
        if eq is None or not eq.converged:
            rng.bit_generator.state = saved
            self._fail(eq, kind, a, b, path, targets)
        work = eq.tissue
        self.recorder.sample_before(t_new, self.tissue, self.reactions, self.potential)
        self._commit(eq)
        self.time = t_new
        self.n_steps += 1
        self.n_events += kind in (0, 1)
        self.recorder.log(time=t_new, kind=kind, a=int(a), b=int(b), value=value, rate_total=total,
                          n_links=work.n_links, iterations=self._iterations, substeps=substeps,
                          factorizations=self._factorizations, residual=eq.residual, wall=self._wall)
        return kind != 3

    def _insert(self, work: Tissue, a: int, b: int) -> None:
        f = self.base_f_star * (self.params.hardening if (self.hardened[a] or self.hardened[b]) else 1.0)
        d = work.link_defaults
        work.add_links(np.array([[a, b]]), k1=d["k1"], k2=d["k2"], k3=d["k3"], f_star=f)

    def _fail(self, eq, kind, a, b, path, targets):
        what = {0: f"removal of link ({a}, {b})", 1: f"insertion of link ({a}, {b})",
                2: "a capped wait", 3: "the final advance"}[kind]
        why = f"no equilibrium ({self._no_eq})" if eq is None else (
            f"Newton did not converge: {eq.reason.name}, {eq.message}")
        saved = self._checkpoint(path, targets) if path is not None else None
        where = f"; last good state checkpointed to {saved}" if saved else ""
        raise PlasticityError(
            f"plasticity stopped at t = {self.time:.6g} s after {self.n_events} events: re-equilibration after "
            f"{what} failed: {why}{where}", self.time, self.n_events, saved, self.result("failed"))

    # ------------------------------------------------------------ the loop
    def loop(self, events, until, path, every, seconds, out, show: bool | None = None) -> PlasticRun:
        targets = dict(events=events, until=until, checkpoint_every=every, checkpoint_seconds=seconds,
                       out=None if out is None else str(out))
        self._wall0 = time.perf_counter()
        last_steps, last_wall = self.n_steps, time.perf_counter()
        reason = "events"
        by_events = events is not None
        with progress(events if by_events else until, "plasticity", quiet=show is False,
                      unit="event" if by_events else "s") as bar:
            bar.update(self.n_events if by_events else self.time)
            while True:
                if events is not None and self.n_events >= events:
                    break
                if until is not None and self.time >= until:
                    reason = "until"
                    break
                before = self.n_events if by_events else self.time
                if not self._step(until, path, targets):
                    reason = "until" if until is not None and self.time >= until else "no_events"
                    break
                bar.update((self.n_events if by_events else self.time) - before)
                wall = time.perf_counter() - self._wall0
                bar.set_postfix_str(f"{self.n_events} events, t = {self.time:.1f} s, "
                                    f"{self.n_steps / max(wall, 1e-9):.1f} steps/s", refresh=False)
                if path is not None and (self.n_steps - last_steps >= every
                                         or time.perf_counter() - last_wall >= seconds):
                    self._checkpoint(path, targets)
                    last_steps, last_wall = self.n_steps, time.perf_counter()
        self.recorder.sample_before(self.time, self.tissue, self.reactions, self.potential, inclusive=True)
        if path is not None:
            self._checkpoint(path, targets)
        run = self.result(reason)
        if out is not None:
            run.save(out)
        return run
