"""Parameters of the plasticity rules and the error a failed run raises.

:class:`PlasticityParams` holds the constants of the paper's plasticity
rules (section "Plasticity"): the removal rate ``A`` and Bell force ``F*``
of eqs ``link_removal``, ``link_removal2``, the insertion rate ``B`` and
range ``d_max`` of eqs ``link_insert``, ``link_insert2``, the relaxation
rate ``C``, target ``d0`` and noise ``sigma`` of eq ``linklength``, and the
choices the paper leaves open (force rule, waiting-time cap, crossing test,
solver settings); :mod:`equitissue.plasticity` documents the defaults and
``docs/design.md`` the reasons. :class:`PlasticityError` is raised when a
re-equilibration fails; it carries the last good state.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..errors import EquitissueError
from ..tissue import Tissue

if TYPE_CHECKING:
    from .result import PlasticRun

__all__ = ["FORCE_RULES", "PlasticityError", "PlasticityParams"]

#: The choices of the force ``F_l`` in Bell's rule (:func:`equitissue.plasticity.bell_force`).
FORCE_RULES = ("axial", "magnitude", "reference")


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
    result : PlasticRun or None
        Everything recorded up to the last good state (None if the initial
        state has no equilibrium).
    """

    def __init__(self, message: str, time: float, event: int, checkpoint: Path | None,
                 result: PlasticRun | None) -> None:
        super().__init__(message)
        self.time = time
        self.event = event
        self.checkpoint = checkpoint
        self.result = result


def _check_polarity(polarity) -> None:
    """Raise ValueError unless ``polarity`` is 3 finite numbers, not all zero."""
    try:
        v = np.asarray(polarity, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"polarity must be 3 numbers, got {polarity!r}") from None
    if v.shape != (3,) or not np.isfinite(v).all():
        raise ValueError(f"polarity must be 3 finite numbers, got {polarity!r}")
    if not np.linalg.norm(v) > 0:
        raise ValueError("polarity must be a non-zero direction (it is normalised), got (0, 0, 0)")


@dataclass(frozen=True)
class PlasticityParams:
    """Parameters of the plasticity rules (defaults: :mod:`equitissue.plasticity`).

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
        Bell force ``F*`` (eq ``link_removal``) as an absolute force in the
        model's force units (those of ``k3 x length``; with ``k3 = 1`` a force
        of 1 stretches a link by one cell size), NOT a multiple of ``F0``: the
        paper's ``F* = F0/3`` is ``f_star = et.force_unit(tissue) / 3``
        (``force_unit``: ``F0 = mean(k3) mean(rest_length)``; 0.385 for a
        ``random_sheet`` whose mean rest length is 1.155, while ``f_star =
        1/3`` gives 0.333). It is used as given: scaling it by ``F0`` here
        would change every run (and study) that passes an absolute value.
        Set: the ``F*`` of new links (the tissue's ``link_defaults["f_star"]``)
        and, on a tissue built with one ``f_star`` for all links, of every
        link; a tissue built with a per-link ``f_star`` array keeps it. None
        keeps the tissue's ``f_star`` (default ``k3 d0 / 3`` per link, i.e.
        ``F0/3``) and gives new links ``link_defaults["f_star"]``.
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
        Fix the rigid-body gauge of free parts
        (:func:`equitissue.solvers.gauge.remove_rigid_motion`).
    reuse_factor : bool
        Re-equilibrate with chord steps from the last factorisation, corrected
        for the changed link (:mod:`equitissue.solvers.chord`), refactorising only when
        they stop contracting; kept in checkpoints.
    stale_steps : bool
        Where more links changed since the kept factorisation than its
        Woodbury correction takes (a leap window), take the first Newton
        step by CG on the exact Hessian preconditioned by that factorisation
        instead of factorising anew (``Workspace(stale_steps=...)``; needs
        ``reuse_factor``). Same equilibria to ``tol``.
    local_hops : int or None
        None (default): after every event the whole tissue is re-equilibrated.
        ``k``: only the particles within ``k`` link hops of the event's two
        particles move (the others are held where they are, as in the authors'
        code, which relaxes 3 hops), to ``tol``; waits without an event
        (capped, final) still relax everything. Needs loads without fixed
        translations or rotations (anchors are fine).

    Raises
    ------
    ValueError
        Unknown ``force_rule``, ``alpha`` outside [0, 1], a negative or
        non-finite rate or ``hardening``, a non-positive or non-finite
        ``d_max``, ``d0``, ``f_star``, ``tol``, a negative ``sigma``, a zero
        or non-finite ``polarity``, a non-positive ``max_wait`` or
        ``max_iter``, ``neighbour_dims`` not None, 2 or 3, or ``local_hops``
        not None or an integer >= 1.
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
    stale_steps: bool = True
    local_hops: int | None = None

    def __post_init__(self) -> None:
        if self.force_rule not in FORCE_RULES:
            raise ValueError(f"force_rule must be one of {FORCE_RULES}, not {self.force_rule!r}")
        if not 0.0 <= self.alpha <= 1.0:
            raise ValueError(f"alpha must be in [0, 1], got {self.alpha}")
        for name in ("removal_rate", "insertion_rate", "relaxation_rate", "hardening"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be a finite number >= 0, got {value}")
        for name in ("d_max", "d0", "sigma", "f_star", "tol"):
            value, least = getattr(self, name), 0.0 if name == "sigma" else None
            if value is not None and not (math.isfinite(value) and (value > 0 or value == least)):
                raise ValueError(f"{name} must be a finite number {'>=' if least == 0 else '>'} 0, got {value}")
        _check_polarity(self.polarity)
        if self.max_wait is not None and not self.max_wait > 0:
            raise ValueError(f"max_wait must be positive or None, got {self.max_wait}")
        if self.neighbour_dims not in (None, 2, 3):
            raise ValueError(f"neighbour_dims must be None, 2 or 3, got {self.neighbour_dims}")
        object.__setattr__(self, "polarity", tuple(float(x) for x in self.polarity))
        if not (isinstance(self.max_iter, (int, np.integer)) and self.max_iter > 0):
            raise ValueError(f"max_iter must be a positive integer, got {self.max_iter!r}")
        if self.local_hops is not None and not (isinstance(self.local_hops, (int, np.integer))
                                                and not isinstance(self.local_hops, bool) and self.local_hops >= 1):
            raise ValueError(f"local_hops must be None or an integer >= 1, got {self.local_hops!r}")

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
            (cell sizes; 1 if it has no links), ``sigma`` to ``2 C (0.05 d0)^2``, ``neighbour_dims``
            to 2 if all its z are equal, else 3.

        Returns
        -------
        PlasticityParams
            A new, fully resolved parameter set (explicit values are kept).
        """
        d0 = float(self.d0) if self.d0 is not None else (
            float(tissue.rest_length.mean()) if tissue.n_links else 1.0)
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
