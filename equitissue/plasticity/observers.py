"""What a plasticity run records, and the files it is stored in.

Samples are taken at fixed times ``t_k = k * interval`` (k = 0, 1, ...).
The state at ``t_k`` is the mechanical equilibrium after the last event at
or before ``t_k`` (between events particles do not move; the paper relaxes
the tissue after each event, section "Plasticity"). Velocities over a lag
``Delta t`` (paper, "Autocorrelation functions") are differences of sampled
positions ``Delta t / interval`` samples apart.

Stored files (written by :meth:`equitissue.plasticity.PlasticRun.save`)
-----------------------------------------------------------------------
``samples.npz``, S samples (arrays; float64 unless noted):

===================  ===========  ============================================
``time``             (S,)         sample times ``t_k``
``positions``        (S, N, 3)    particle positions (if ``Observers.positions``)
``orientations``     (S, N, 3, 3) orientations (if ``Observers.orientations``)
``held``             (K,) int64   particles with an anchor or a fixed translation
``held_reactions``   (S, K, 3)    force the anchors/constraints exert on them
                                  (``Equilibrium.reactions``, eq ``fix1``)
``groups``           (N,) int8    0 = low stripe, 1 = high stripe, -1 = neither
                                  (stripes of ``fraction`` along ``axis`` at t = 0)
``group_force``      (S, 2, 3)    summed reactions on the low / high stripe
``strain``           (S,)         ``(c_high - c_low) / (c_high - c_low)|_0 - 1``,
                                  ``c`` = mean coordinate of a stripe along ``axis``
``width_profile``    (S, B)       transverse extent (max - min of the other
                                  in-plane coordinate) in B equal bins along
                                  ``axis`` between the current extremes (NaN: empty)
``n_links``          (S,) int64   number of links
``n_links_par``      (S,) int64   links within 45 degrees of ``axis``
``link_length_par``  (S,)         their mean current length
``link_length_perp`` (S,)         mean current length of the other links
``rest_length_mean`` (S,)         mean rest length ``ell`` (eq ``linklength``)
``elastic_energy``   (S,)         sum of link energies
``potential``        (S,)         ``Pi`` (``Equilibrium.energy``)
===================  ===========  ============================================

``events.npz``, one row per step (an event, or a rest-length advance without
event), E rows:

=================  ==========  ===============================================
``time``           (E,)        time after the step
``kind``           (E,) int8   :class:`~equitissue.plasticity.events.EventKind`:
                               0 removal (eqs ``link_removal``/``link_removal2``),
                               1 insertion (eqs ``link_insert``/``link_insert2``),
                               2 capped wait (no event, rest lengths advanced),
                               3 final advance to ``until``
``a``, ``b``       (E,) int64  particles of the link (-1 for kinds 2, 3)
``value``          (E,)        removal: Bell force ``F_l``; insertion: distance
``rate_total``     (E,)        total Gillespie rate before the step
``n_links``        (E,) int64  links after the step
``iterations``     (E,) int64  Newton iterations of the re-equilibration
``factorizations`` (E,) int64  numeric factorisations it took
``substeps``       (E,) int64  continuation solves (0: direct Newton converged)
``residual``       (E,)        its final residual
``wall``           (E,)        its wall time in seconds (not reproducible)
=================  ==========  ===============================================

``tissue.npz``: the final state and the loads in the save format of
:func:`equitissue.io.save` (``tissue/<field>`` for every field of
``Tissue.FIELDS``, ``loads/<field>``, ``meta`` with the parameters and the
seed); read it with :func:`equitissue.io.load`.

``run.json``: parameters, seed, observer settings, final time, event count,
stop reason and run statistics.

All arrays except ``wall`` are bit-for-bit reproducible for a given seed,
also across a checkpoint and resume.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from .events import EVENT_KINDS

__all__ = ["EVENT_KINDS", "Observers", "Recorder"]

_AXIS = {"x": 0, "y": 1, "z": 2}
_EVENT_INT = ("kind", "a", "b", "n_links", "iterations", "factorizations", "substeps")
_EVENT_FLOAT = ("time", "value", "rate_total", "residual", "wall")
_SAMPLE_SCALARS = ("time", "strain", "rest_length_mean", "elastic_energy", "potential",
                   "link_length_par", "link_length_perp")
_SAMPLE_INTS = ("n_links", "n_links_par")
_PER_PARTICLE = ("positions", "orientations", "held_reactions")


@dataclass(frozen=True)
class Observers:
    """What to sample and how often.

    Parameters
    ----------
    interval : float
        Time between samples (s; the paper's unit ``1/B``).
    positions, orientations : bool
        Store particle positions / orientations at every sample.
    axis : {"x", "y"}
        Load axis: stripes, strain, width profile and link orientation
        classes refer to it.
    fraction : float
        Width of the low / high stripes (paper: 10%).
    profile_bins : int
        Bins of the width profile along ``axis``.

    Raises
    ------
    ValueError
        ``interval`` is not positive, or ``axis`` is not ``"x"`` or ``"y"``.
    """

    interval: float = 1.0
    positions: bool = True
    orientations: bool = False
    axis: str = "x"
    fraction: float = 0.1
    profile_bins: int = 10

    def __post_init__(self) -> None:
        if not self.interval > 0:
            raise ValueError(f"interval must be positive, got {self.interval}")
        if self.axis not in ("x", "y"):
            raise ValueError(f"axis must be 'x' or 'y', got {self.axis!r}")

    def to_json(self) -> dict:
        """The settings as a JSON-serialisable dict (``Observers(**d)`` rebuilds them).

        Returns
        -------
        dict
            One entry per field.
        """
        return asdict(self)


def _stripes(c: np.ndarray, fraction: float) -> tuple[np.ndarray, np.ndarray]:
    lo, hi = c.min(), c.max()
    return np.flatnonzero(c < lo + fraction * (hi - lo)), np.flatnonzero(c > hi - fraction * (hi - lo))


class Recorder:
    """Buffers of samples and of the event log of one run (module docstring).

    Parameters
    ----------
    config : Observers
        What to sample and how often.
    tissue : Tissue
        State at t = 0 (fixes the stripes and the reference length).
    loads : Loads
        Fixes the held particles.
    """

    def __init__(self, config: Observers, tissue, loads) -> None:
        self.config = config
        ax = _AXIS[config.axis]
        c = tissue.positions[:, ax]
        low, high = _stripes(c, config.fraction)
        self.groups = np.full(tissue.n_particles, -1, dtype=np.int8)
        self.groups[low], self.groups[high] = 0, 1
        self.reference = float(c[high].mean() - c[low].mean()) if len(low) and len(high) else 1.0
        self.held = _held(loads)
        self.samples: dict[str, list] = {k: [] for k in self._sample_keys()}
        self.sizes: list[tuple[int, int]] = []  # (particles, held particles) of each sample
        self.events: dict[str, list] = {k: [] for k in _EVENT_INT + _EVENT_FLOAT}

    def remap(self, parents: np.ndarray, loads) -> None:
        """Follow a change of the particle set (``Change.parents``; later samples have the new size).

        The stripes carry over from the parents (a new particle without one is
        in neither); the held particles are those of the remapped ``loads``.

        Parameters
        ----------
        parents : ndarray (N_new,) of int
            Parent of each new particle (-1: none).
        loads : Loads
            The run's loads remapped to the new particles.
        """
        parents = np.asarray(parents)
        self.groups = np.where(parents >= 0, self.groups[np.maximum(parents, 0)], -1).astype(np.int8)
        self.held = _held(loads)

    # ---------------------------------------------------------------- samples
    def _sample_keys(self) -> list[str]:
        keys = [*_SAMPLE_SCALARS, *_SAMPLE_INTS, "held_reactions", "group_force", "width_profile"]
        if self.config.positions:
            keys.append("positions")
        if self.config.orientations:
            keys.append("orientations")
        return keys

    @property
    def n_samples(self) -> int:
        """Number of samples recorded so far."""
        return len(self.samples["time"])

    def next_time(self) -> float:
        """Time of the next sample.

        Returns
        -------
        float
            ``n_samples * interval``, in s (``1/B = 1 s``).
        """
        return self.n_samples * self.config.interval

    def sample_before(self, t: float, tissue, reactions: np.ndarray, potential: float,
                      inclusive: bool = False) -> None:
        """Record every pending sample with ``t_k < t`` (``<=`` if ``inclusive``).

        The samples are taken from the state ``tissue`` (the equilibrium
        holding until ``t``: between events particles do not move).

        Parameters
        ----------
        t : float
            Time the state is replaced (s, ``1/B = 1 s``).
        tissue : Tissue
            The equilibrium holding until ``t`` (positions in cell sizes).
        reactions : ndarray (N, 3)
            Forces the anchors/constraints exert on the particles
            (``Equilibrium.reactions``, eq ``fix1``), in ``F0 = k3 d0``.
        potential : float
            ``Pi`` of that equilibrium (``Equilibrium.energy``), in ``F0 d0``.
        inclusive : bool, default False
            Also record a sample due exactly at ``t`` (used at the end of a run).
        """
        while self.next_time() < t or (inclusive and self.next_time() <= t):
            self._record(self.next_time(), tissue, reactions, potential)

    def _record(self, t: float, tissue, reactions: np.ndarray, potential: float) -> None:
        from ..mechanics.paper_form import link_energies

        cfg, s = self.config, self.samples
        ax, other = _AXIS[cfg.axis], 1 - _AXIS[cfg.axis]
        pos = tissue.positions
        s["time"].append(t)
        self.sizes.append((tissue.n_particles, len(self.held)))
        low, high = self.groups == 0, self.groups == 1
        sep = pos[high, ax].mean() - pos[low, ax].mean() if low.any() and high.any() else self.reference
        s["strain"].append(float(sep / self.reference - 1.0))
        s["rest_length_mean"].append(float(tissue.rest_length.mean()) if tissue.n_links else np.nan)
        s["elastic_energy"].append(float(link_energies(tissue).sum()))
        s["potential"].append(float(potential))
        d = pos[tissue.links[:, 1]] - pos[tissue.links[:, 0]]
        length = np.linalg.norm(d, axis=1)
        par = np.abs(d[:, ax]) >= np.abs(d[:, other])
        s["n_links"].append(tissue.n_links)
        s["n_links_par"].append(int(par.sum()))
        s["link_length_par"].append(float(length[par].mean()) if par.any() else np.nan)
        s["link_length_perp"].append(float(length[~par].mean()) if (~par).any() else np.nan)
        s["held_reactions"].append(reactions[self.held].copy())
        s["group_force"].append(np.stack([reactions[low].sum(axis=0), reactions[high].sum(axis=0)]))
        s["width_profile"].append(_width_profile(pos[:, ax], pos[:, other], cfg.profile_bins))
        if cfg.positions:
            s["positions"].append(pos.copy())
        if cfg.orientations:
            s["orientations"].append(tissue.orientations.copy())

    # ----------------------------------------------------------------- events
    def log(self, **row) -> None:
        """Append one row to the event log (all columns of the module docstring).

        Parameters
        ----------
        **row
            One value per ``events.npz`` column (``time``, ``kind``, ``a``,
            ``b``, ``value``, ``rate_total``, ``n_links``, ``iterations``,
            ``factorizations``, ``substeps``, ``residual``, ``wall``).

        Raises
        ------
        KeyError
            A column is missing from ``row``.
        """
        for k, column in self.events.items():
            column.append(row[k])

    # ----------------------------------------------------------------- arrays
    def sample_arrays(self) -> dict[str, np.ndarray]:
        """Samples as arrays (the ``samples.npz`` members).

        Returns
        -------
        dict of ndarray
            The ``samples.npz`` members of the module docstring (empty
            arrays of the right trailing shape before the first sample). If
            the particle count changed during the run, the per-particle
            samples are padded with NaN to the largest count and
            ``n_particles``, ``n_held`` (S,) give each sample's sizes.
        """
        shape = (len(self.groups), self.config.profile_bins)
        ragged = len(set(self.sizes)) > 1
        out = {}
        for k, v in self.samples.items():
            if k in _SAMPLE_INTS:
                out[k] = np.asarray(v, dtype=np.int64)
            elif ragged and k in _PER_PARTICLE:
                out[k] = _padded(v)
            elif len(v):
                out[k] = np.asarray(v, dtype=float)
            else:
                out[k] = np.zeros((0, *self._empty_shape(k, shape)))
        out["held"] = self.held
        out["groups"] = self.groups
        if ragged:
            sizes = np.asarray(self.sizes, dtype=np.int64).reshape(-1, 2)
            out["n_particles"], out["n_held"] = sizes[:, 0], sizes[:, 1]
        return out

    def _empty_shape(self, key: str, shape: tuple[int, int]) -> tuple[int, ...]:
        n, bins = shape
        return {"held_reactions": (len(self.held), 3), "group_force": (2, 3), "width_profile": (bins,),
                "positions": (n, 3), "orientations": (n, 3, 3)}.get(key, ())

    def event_arrays(self) -> dict[str, np.ndarray]:
        """Event log as arrays (the ``events.npz`` members).

        Returns
        -------
        dict of ndarray
            The ``events.npz`` columns of the module docstring.
        """
        out = {k: np.asarray(self.events[k], dtype=np.int64) for k in _EVENT_INT}
        out["kind"] = out["kind"].astype(np.int8)
        out.update({k: np.asarray(self.events[k], dtype=float) for k in _EVENT_FLOAT})
        return out

    def state_arrays(self) -> dict[str, np.ndarray]:
        """Everything needed to rebuild this recorder (for checkpoints).

        Returns
        -------
        dict of ndarray
            Samples prefixed ``sample_``, events prefixed ``event_`` and the
            reference stripe separation ``recorder_reference``.
        """
        out = {f"sample_{k}": v for k, v in self.sample_arrays().items()}
        out.update({f"event_{k}": v for k, v in self.event_arrays().items()})
        out["recorder_reference"] = np.array(self.reference)
        out["recorder_sizes"] = np.asarray(self.sizes, dtype=np.int64).reshape(-1, 2)
        return out

    @classmethod
    def from_state(cls, config: Observers, arrays: dict[str, np.ndarray]) -> Recorder:
        """Inverse of :meth:`state_arrays`.

        Parameters
        ----------
        config : Observers
            The settings of the original recorder.
        arrays : dict of ndarray
            As returned by :meth:`state_arrays` (e.g. read from a checkpoint).

        Returns
        -------
        Recorder
        """
        rec = object.__new__(cls)
        rec.config = config
        rec.groups = arrays["sample_groups"].astype(np.int8)
        rec.held = arrays["sample_held"].astype(np.int64)
        rec.reference = float(arrays["recorder_reference"])
        rec.samples = {}
        n_samples = len(arrays["sample_time"])
        sizes = arrays.get("recorder_sizes")  # absent before format 3: every sample of the same size
        rec.sizes = ([(len(rec.groups), len(rec.held))] * n_samples if sizes is None
                     else [(int(a), int(b)) for a, b in sizes])
        for k in rec._sample_keys():
            a = arrays[f"sample_{k}"]
            rec.samples[k] = [int(x) for x in a] if k in _SAMPLE_INTS else (
                [float(x) for x in a] if a.ndim == 1 else list(a))
            if k in _PER_PARTICLE and len(set(rec.sizes)) > 1:  # padded: cut each sample to its size
                col = 0 if k != "held_reactions" else 1
                rec.samples[k] = [x[:size[col]] for x, size in zip(rec.samples[k], rec.sizes, strict=True)]
        rec.events = {}
        for k in _EVENT_INT:
            rec.events[k] = [int(x) for x in arrays[f"event_{k}"]]
        for k in _EVENT_FLOAT:
            rec.events[k] = [float(x) for x in arrays[f"event_{k}"]]
        return rec


def _held(loads) -> np.ndarray:
    """Particles with an anchor or a fixed translation (int64)."""
    fixed = ~loads.free_translation.all(axis=1)
    return np.flatnonzero(fixed | (loads.anchor_stiffness > 0)).astype(np.int64)


def _padded(rows: list) -> np.ndarray:
    """Arrays of different first lengths stacked, NaN-padded to the longest."""
    longest = max(len(r) for r in rows)
    out = np.full((len(rows), longest, *np.shape(rows[0])[1:]), np.nan)
    for i, r in enumerate(rows):
        out[i, :len(r)] = r
    return out


def _width_profile(c: np.ndarray, w: np.ndarray, bins: int) -> np.ndarray:
    """Transverse extent ``max w - min w`` in ``bins`` equal bins of ``c``."""
    edges = np.linspace(c.min(), c.max(), bins + 1)
    which = np.clip(np.searchsorted(edges, c, side="right") - 1, 0, bins - 1)
    hi = np.full(bins, -np.inf)
    lo = np.full(bins, np.inf)
    np.maximum.at(hi, which, w)
    np.minimum.at(lo, which, w)
    out = hi - lo
    out[~np.isfinite(out)] = np.nan
    return out
