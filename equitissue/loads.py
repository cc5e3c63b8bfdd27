"""External loads and constraints: dead forces and torques, anchor springs
(eq ``fix1``), the projectors ``P_i``, ``Q_i`` of eqs ``relaxF``, ``relaxM``,
and an optional per-link factor on the rest lengths (``ell`` of eq ``Fpara``:
an imposed growth or contraction, e.g. apical constriction).

Constraints are per degree of freedom in the lab frame: each of a particle's
three translations and three rotations is free or fixed. "Along one axis"
(``P_i = e e^T`` with ``e`` a coordinate axis) is fixing the other two.
"""

from __future__ import annotations

import numpy as np

from .errors import InvalidLoadsError, require_tissue

__all__ = ["Loads"]

_AXES = {"x": 0, "y": 1, "z": 2}


def _axes(axes: str) -> list[int]:
    try:
        return [_AXES[a] for a in axes]
    except KeyError:
        raise InvalidLoadsError("axes", f"must be letters from 'xyz', got {axes!r}") from None


class Loads:
    """Everything acting on a tissue from outside.

    Parameters
    ----------
    tissue : Tissue
        The tissue the loads apply to (fixes the particle count N and the
        default anchor points).
    forces, torques : array_like (N, 3), optional
        Dead external forces ``F_ext`` and torques ``M_ext`` (model units,
        force unit ``F0 = k3 d0``, torques in ``F0 d0``); default zero.
    anchor_stiffness : array_like (N,) or float, optional
        Spring constants ``k0`` of anchors (eq ``fix1``), force per length
        (units of ``k3``); 0 = no anchor. A scalar applies to every particle.
    anchor_points : array_like (N, 3), optional
        Anchor points ``r0`` (cell sizes ``d0``); default the tissue's current
        positions.
    free_translation, free_rotation : array_like (N, 3) of bool, optional
        Which lab-frame translations and rotations may move (the diagonal of
        ``P_i`` and ``Q_i``); default all free.
    targets : array_like (N, 3), optional
        Prescribed positions of fixed translations (displacement control):
        a fixed coordinate with a finite target is moved there before the
        solve (and in increments by load stepping); NaN (default): held
        where it is.
    rest_scale : array_like (M,) or float, optional
        Per-link factor on the tissue's rest lengths ``ell`` (eq ``Fpara``),
        positive: the energy, forces and stiffness under these loads use
        ``rest_scale * ell`` (:meth:`applied_to`; the tissue itself is not
        changed). ``M`` is the tissue's link count; a scalar applies to every
        link. Default None: factor 1 (nothing stored). Load stepping ramps
        forces and targets, not this factor.

    Raises
    ------
    InvalidLoadsError
        Wrong shapes, NaN/Inf, negative stiffness, naming the first bad particle
        (for ``rest_scale``: the first bad link).
    """

    #: Every array field, in the order they are stored.
    FIELDS: tuple[str, ...] = ("forces", "torques", "anchor_stiffness", "anchor_points",
                               "free_translation", "free_rotation", "targets")
    #: Fields that may be None (not stored then): the per-link rest-length factor.
    OPTIONAL: tuple[str, ...] = ("rest_scale",)

    def __init__(
        self,
        tissue,
        forces=None,
        torques=None,
        anchor_stiffness=None,
        anchor_points=None,
        free_translation=None,
        free_rotation=None,
        targets=None,
        rest_scale=None,
    ) -> None:
        require_tissue(tissue, "Loads")
        self._fill(tissue.n_particles, tissue.n_links, tissue.positions, forces, torques, anchor_stiffness,
                   anchor_points, free_translation, free_rotation, targets, rest_scale)

    def _fill(self, n: int, n_links: int | None, positions, forces, torques, anchor_stiffness, anchor_points,
              free_translation, free_rotation, targets, rest_scale) -> None:
        """Check and set every field for ``n`` particles and ``n_links`` links (None: as ``rest_scale`` has)."""
        self.n_particles = n
        if rest_scale is not None and n_links is None:
            n_links = np.size(rest_scale)
        self.rest_scale = None if rest_scale is None else _rest_scale(rest_scale, n_links)
        self.forces = _vectors("forces", forces, n)
        self.torques = _vectors("torques", torques, n)
        k0 = np.zeros(n) if anchor_stiffness is None else np.asarray(anchor_stiffness, float)
        if k0.ndim == 0:
            k0 = np.full(n, float(k0))
        self.anchor_stiffness = _checked("anchor_stiffness", k0, (n,))
        if (self.anchor_stiffness < 0).any():
            i = int(np.flatnonzero(self.anchor_stiffness < 0)[0])
            raise InvalidLoadsError("anchor_stiffness", "must be non-negative", i)
        points = positions if anchor_points is None else anchor_points
        self.anchor_points = _checked("anchor_points", np.array(points, float), (n, 3))
        self.free_translation = _mask("free_translation", free_translation, n)
        self.free_rotation = _mask("free_rotation", free_rotation, n)
        self.targets = np.full((n, 3), np.nan) if targets is None else np.array(targets, dtype=float)
        if self.targets.shape != (n, 3) or np.isinf(self.targets).any():
            raise InvalidLoadsError("targets", f"must be finite or NaN with shape {(n, 3)}")

    # --------------------------------------------------------------- builders
    def _particles(self, particles) -> np.ndarray:
        idx = np.asarray(particles).reshape(-1)
        if idx.dtype == bool:
            if idx.size != self.n_particles:
                raise InvalidLoadsError("particles", f"boolean mask of size {idx.size}, expected {self.n_particles}")
            return np.flatnonzero(idx)
        if idx.size and not np.issubdtype(idx.dtype, np.integer):
            raise InvalidLoadsError("particles", f"must be integer indices, got {idx.dtype}")
        bad = (idx < 0) | (idx >= self.n_particles)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise InvalidLoadsError("particles", f"particle {idx[i]} does not exist (N = {self.n_particles})", i)
        return idx.astype(np.int64)

    def prescribe(self, particles, positions, axes: str = "xyz") -> Loads:
        """Displacement control: fix ``particles`` along ``axes`` at prescribed ``positions``.

        Parameters
        ----------
        particles : int, array_like of int, or boolean mask (N,)
            The particles to move and hold.
        positions : array_like (K, 3)
            Their prescribed positions (cell sizes); only ``axes`` are used.
        axes : str, default "xyz"
            Lab-frame axes to prescribe.

        Returns
        -------
        Loads
            ``self`` (modified in place), for chaining.

        Raises
        ------
        InvalidLoadsError
            Bad particles or axes, or ``positions`` of the wrong shape or not finite.
        """
        idx, ax = self._particles(particles), _axes(axes)
        pos = np.asarray(positions, dtype=float).reshape(len(idx), 3) if np.size(positions) == 3 * len(idx) \
            else None
        if pos is None or not np.isfinite(pos).all():
            raise InvalidLoadsError("positions", f"must be finite with shape ({len(idx)}, 3)")
        self.free_translation[np.ix_(idx, ax)] = False
        self.targets[np.ix_(idx, ax)] = pos[:, ax]
        return self

    def prescribed(self, positions: np.ndarray, fraction: float = 1.0) -> np.ndarray:
        """``positions`` with the prescribed coordinates moved ``fraction`` of the way to their targets.

        Parameters
        ----------
        positions : ndarray (N, 3)
            Current positions (cell sizes).
        fraction : float, default 1
            0: unchanged; 1: at the targets (load stepping uses the fractions in between).

        Returns
        -------
        ndarray (N, 3)
            A new array.
        """
        out = np.array(positions, dtype=float)
        on = ~np.isnan(self.targets) & ~self.free_translation
        out[on] = positions[on] + fraction * (self.targets[on] - positions[on])
        return out

    @property
    def has_targets(self) -> bool:
        """True if some fixed coordinate has a prescribed target (displacement control)."""
        return bool((~np.isnan(self.targets) & ~self.free_translation).any())

    def in_plane(self, tol: float = 0.0) -> bool:
        """True if these loads push and turn only in the z = 0 plane.

        Forces in the plane and torques about z exactly; anchors and displacement
        targets within ``tol`` of the plane.

        Parameters
        ----------
        tol : float, default 0.0
            Largest |z| of an anchor point (of a particle with an anchor) or a target.

        Returns
        -------
        bool
        """
        if np.abs(self.forces[:, 2]).max() > 0 or np.abs(self.torques[:, :2]).max() > 0:
            return False
        anchored = self.anchor_stiffness > 0
        if anchored.any() and np.abs(self.anchor_points[anchored, 2]).max() > tol:
            return False
        return not np.nanmax(np.abs(self.targets[:, 2]), initial=0.0) > tol

    def fix(self, particles, axes: str = "xyz") -> Loads:
        """Fix the translations of ``particles`` along ``axes`` (eq ``relaxF``).

        Sets the corresponding diagonal entries of the projector ``P_i`` to 0.

        Parameters
        ----------
        particles : int, array_like of int, or boolean mask (N,)
            The particles to constrain.
        axes : str, default "xyz"
            Lab-frame axes to fix, letters from ``"xyz"``; ``"xyz"`` immobilises
            the particles.

        Returns
        -------
        Loads
            ``self`` (modified in place), for chaining.

        Raises
        ------
        InvalidLoadsError
            ``axes`` holds a letter other than x, y, z, or ``particles`` names a
            particle that does not exist / is a mask of the wrong size.
        """
        self.free_translation[np.ix_(self._particles(particles), _axes(axes))] = False
        return self

    def slide(self, particles, axis: str) -> Loads:
        """Let ``particles`` translate along one coordinate ``axis`` only.

        The projector of eq ``relaxF`` becomes ``P_i = e e^T`` with ``e`` the
        unit vector of ``axis`` (the other two translations are fixed); the
        shear scene uses ``axis="x"``.

        Parameters
        ----------
        particles : int, array_like of int, or boolean mask (N,)
            The particles to constrain.
        axis : {"x", "y", "z"}
            The one lab-frame axis along which they may still move.

        Returns
        -------
        Loads
            ``self`` (modified in place), for chaining.

        Raises
        ------
        InvalidLoadsError
            ``axis`` is not one of ``"x"``, ``"y"``, ``"z"``, or ``particles``
            is invalid.
        """
        others = "".join(a for a in "xyz" if a != axis)
        if len(others) != 2:
            raise InvalidLoadsError("axis", f"must be one of 'x', 'y', 'z', got {axis!r}")
        return self.fix(particles, others)

    def lock_rotation(self, particles, axes: str = "xyz") -> Loads:
        """Lock the rotations of ``particles`` (``Q_i = 0``, eq ``relaxM``).

        Parameters
        ----------
        particles : int, array_like of int, or boolean mask (N,)
            The particles whose orientation is held.
        axes : str, default "xyz"
            Lab-frame rotation axes to lock, letters from ``"xyz"``; the
            default locks all three (``Q_i = 0``).

        Returns
        -------
        Loads
            ``self`` (modified in place), for chaining.

        Raises
        ------
        InvalidLoadsError
            ``axes`` holds a letter other than x, y, z, or ``particles`` is
            invalid.
        """
        self.free_rotation[np.ix_(self._particles(particles), _axes(axes))] = False
        return self

    def anchor(self, particles, k0: float, points=None) -> Loads:
        """Tie ``particles`` by springs of constant ``k0`` to ``points`` (eq ``fix1``).

        Each anchored particle feels ``F_i^ext = -k0 (r_i - r0_i)``.

        Parameters
        ----------
        particles : int, array_like of int, or boolean mask (N,)
            The particles to anchor.
        k0 : float
            Spring constant, force per length (``F0 / d0``, i.e. units of
            ``k3``); the paper uses ``k0 = 10 k3``. 0 removes the anchor.
        points : array_like (K, 3), optional
            Anchor points ``r0`` (cell sizes ``d0``), one per particle; default
            their anchor points, initially the current positions.

        Returns
        -------
        Loads
            ``self`` (modified in place), for chaining.

        Raises
        ------
        InvalidLoadsError
            ``k0`` is negative or not finite, ``points`` has the wrong shape or
            is NaN/Inf, or ``particles`` is invalid.
        """
        idx = self._particles(particles)
        if not np.isfinite(k0) or k0 < 0:
            raise InvalidLoadsError("k0", f"must be finite and non-negative, got {k0}")
        self.anchor_stiffness[idx] = k0
        if points is not None:
            self.anchor_points[idx] = _checked("points", np.array(points, float), (len(idx), 3))
        return self

    def add_force(self, particles, force) -> Loads:
        """Add the dead force ``force`` (3,) or (K, 3) to ``particles``.

        Forces accumulate: calling twice on a particle adds both.

        Parameters
        ----------
        particles : int, array_like of int, or boolean mask (N,)
            The K particles to load.
        force : array_like (3,) or (K, 3)
            Force per particle in ``F0 = k3 d0``; a single (3,) vector is
            applied to each of them.

        Returns
        -------
        Loads
            ``self`` (modified in place), for chaining.

        Raises
        ------
        InvalidLoadsError
            ``force`` is NaN/Inf or does not broadcast to (K, 3), or
            ``particles`` is invalid.
        """
        idx = self._particles(particles)
        f = np.broadcast_to(np.asarray(force, float), (len(idx), 3))
        np.add.at(self.forces, idx, _checked("force", np.array(f), (len(idx), 3)))
        return self

    # ------------------------------------------------------ particle changes
    def remap(self, parents, tissue) -> Loads:
        """These loads carried over to a changed particle set (e.g. after a cell division).

        Particle ``i`` of ``tissue`` comes from particle ``parents[i]`` of the
        tissue these loads were built for (-1: a new particle without a
        parent). Anchors (stiffness and point), fixed translations and
        rotations and targets are copied from the parent; the dead forces and
        torques of a parent are split equally among the particles that come
        from it, so each surviving parent's total is conserved (those of a
        parent with no particle left, e.g. an extruded cell, are dropped). A
        particle with parent -1 is unloaded and free.

        Parameters
        ----------
        parents : array_like (N_new,) of int
            Parent of each particle of ``tissue``, in ``[-1, N)``.
        tissue : Tissue
            The new tissue (its positions are the anchor points of new particles).

        Returns
        -------
        Loads
            New loads for ``tissue``; ``self`` is unchanged.

        Raises
        ------
        InvalidLoadsError
            ``parents`` is not (N_new,) integers in ``[-1, N)`` (the message
            names the first bad entry).
        """
        par = np.asarray(parents)
        n_new = tissue.n_particles
        if par.shape != (n_new,) or (par.size and not np.issubdtype(par.dtype, np.integer)):
            raise InvalidLoadsError("parents", f"must be ({n_new},) integers, got {par.dtype} {par.shape}")
        bad = (par < -1) | (par >= self.n_particles)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise InvalidLoadsError("parents", f"{par[i]} is not -1 or a particle in [0, {self.n_particles})", i)
        has, at = par >= 0, np.maximum(par, 0).astype(np.int64)
        share = np.zeros(n_new)
        if has.any():
            children = np.bincount(par[has], minlength=self.n_particles)
            share[has] = 1.0 / children[par[has]]
        new = Loads(tissue)
        new.forces = np.where(has[:, None], self.forces[at] * share[:, None], 0.0)
        new.torques = np.where(has[:, None], self.torques[at] * share[:, None], 0.0)
        new.anchor_stiffness = np.where(has, self.anchor_stiffness[at], 0.0)
        new.anchor_points = np.where(has[:, None], self.anchor_points[at], tissue.positions)
        new.free_translation = np.where(has[:, None], self.free_translation[at], True)
        new.free_rotation = np.where(has[:, None], self.free_rotation[at], True)
        new.targets = np.where(has[:, None], self.targets[at], np.nan)
        return new

    # ---------------------------------------------------------- serialisation
    def to_arrays(self, prefix: str = "loads/") -> dict[str, np.ndarray]:
        """Every field as named arrays (the one serialisation of loads; see
        :meth:`equitissue.Tissue.to_arrays`).

        Parameters
        ----------
        prefix : str, default "loads/"
            Prepended to every key.

        Returns
        -------
        dict of ndarray
            The arrays of :attr:`FIELDS` and of the :attr:`OPTIONAL` ones that are set (not copied).
        """
        keys = self.FIELDS + tuple(k for k in self.OPTIONAL if getattr(self, k) is not None)
        return {prefix + k: getattr(self, k) for k in keys}

    @classmethod
    def from_arrays(cls, tissue, arrays, prefix: str = "loads/") -> Loads:
        """The loads :meth:`to_arrays` wrote, checked against ``tissue``.

        Parameters
        ----------
        tissue : Tissue or None
            The tissue they apply to. None: sized by the stored arrays themselves (e.g. the
            entries of a plastic run's load schedule, checked against the run's tissue where
            they apply).
        arrays : mapping of str to ndarray
            E.g. an open ``.npz`` archive; other keys are ignored.
        prefix : str, default "loads/"
            As given to :meth:`to_arrays`.

        Returns
        -------
        Loads

        Raises
        ------
        InvalidLoadsError
            A field is missing, or the arrays do not fit ``tissue``.
        """
        missing = [k for k in cls.FIELDS if prefix + k not in arrays and k != "targets"]  # targets: newer
        if missing:
            raise InvalidLoadsError(missing[0], "is missing from the stored arrays")
        keys = cls.FIELDS + cls.OPTIONAL  # an absent optional field is None (rest_scale: factor 1)
        fields = dict.fromkeys(keys)
        fields.update({k: np.array(arrays[prefix + k]) for k in keys if prefix + k in arrays})
        if tissue is not None:
            return cls(tissue, **fields)
        loads = object.__new__(cls)
        loads._fill(len(fields["forces"]), None, fields["anchor_points"], **fields)
        return loads

    # ---------------------------------------------------------------- queries
    def copy(self) -> Loads:
        """An independent copy (all arrays copied).

        Returns
        -------
        Loads
            A new object; editing it leaves ``self`` unchanged.
        """
        new = object.__new__(Loads)
        new.__dict__ = {k: v.copy() if isinstance(v, np.ndarray) else v for k, v in self.__dict__.items()}
        return new

    @property
    def has_anchors(self) -> bool:
        """True if any particle has an anchor spring (``k0 > 0``, eq ``fix1``)."""
        return bool(self.anchor_stiffness.any())

    @property
    def is_constrained(self) -> bool:
        """True if any translation or rotation is fixed (``P_i``, ``Q_i`` not identity)."""
        return not (self.free_translation.all() and self.free_rotation.all())

    def check(self, tissue) -> None:
        """Raise :class:`InvalidLoadsError` if these loads do not fit ``tissue``.

        Parameters
        ----------
        tissue : Tissue
            The tissue the loads are to be applied to.

        Raises
        ------
        InvalidLoadsError
            The particle counts differ, or an array has the wrong shape or
            holds NaN/Inf.
        """
        if tissue.n_particles != self.n_particles:
            raise InvalidLoadsError(
                "loads", f"built for {self.n_particles} particles, tissue has {tissue.n_particles}"
            )
        for name in ("forces", "torques", "anchor_points"):
            _checked(name, getattr(self, name), (self.n_particles, 3))
        _checked("anchor_stiffness", self.anchor_stiffness, (self.n_particles,))
        if self.rest_scale is not None:
            _rest_scale(self.rest_scale, tissue.n_links)

    def applied_to(self, tissue):
        """The tissue whose energy these loads' equilibria minimise: ``tissue`` itself, or with
        ``rest_scale`` a copy whose rest lengths are ``rest_scale * ell`` (eq ``Fpara``).

        The one place where the factor reaches the kernels: :func:`equitissue.equilibrate`,
        :func:`equitissue.continuation`, :func:`equitissue.check_stability` and
        :func:`equitissue.stiffness_matrix` evaluate the links on this tissue.

        Parameters
        ----------
        tissue : Tissue
            The tissue the loads were built for.

        Returns
        -------
        Tissue
            ``tissue`` (no factor) or a new tissue (factor applied).

        Raises
        ------
        InvalidLoadsError
            ``rest_scale`` does not fit the tissue's links.
        """
        if self.rest_scale is None:
            return tissue
        scaled = tissue.copy()
        scaled.rest_length = tissue.rest_length * _rest_scale(self.rest_scale, tissue.n_links)
        return scaled

    def anchor_forces(self, positions: np.ndarray) -> np.ndarray:
        """Forces of the anchor springs ``-k0 (r - r0)`` (eq ``fix1``), (N, 3).

        Parameters
        ----------
        positions : ndarray (N, 3)
            Particle positions ``r`` in cell sizes ``d0``.

        Returns
        -------
        ndarray (N, 3)
            Anchor forces in ``F0 = k3 d0``; zero rows for unanchored particles.
        """
        return -self.anchor_stiffness[:, None] * (positions - self.anchor_points)

    def anchor_energy(self, positions: np.ndarray) -> float:
        """``sum_i k0_i/2 |r_i - r0_i|^2``: the elastic energy of the anchors (eq ``fix1``).

        Parameters
        ----------
        positions : ndarray (N, 3)
            Particle positions ``r`` in cell sizes ``d0``.

        Returns
        -------
        float
            Energy in ``F0 d0 = k3 d0^2``.
        """
        dr = positions - self.anchor_points
        return 0.5 * float(np.sum(self.anchor_stiffness * np.einsum("ij,ij->i", dr, dr)))

    def __repr__(self) -> str:
        loaded = int(np.any(self.forces != 0, axis=1).sum())
        return (
            f"Loads(n_particles={self.n_particles}, loaded={loaded}, "
            f"anchored={int((self.anchor_stiffness > 0).sum())}, "
            f"fixed_dofs={int((~self.free_translation).sum() + (~self.free_rotation).sum())}"
            + (")" if self.rest_scale is None else f", rest_scale in [{self.rest_scale.min():.4g}, "
               f"{self.rest_scale.max():.4g}])")
        )


def _checked(field: str, a: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    if a.shape != shape:
        raise InvalidLoadsError(field, f"has shape {a.shape}, expected {shape}")
    bad = ~np.isfinite(a)
    if bad.any():
        i = int(np.flatnonzero(bad.reshape(shape[0], -1).any(axis=1))[0])
        raise InvalidLoadsError(field, "is NaN or infinite", i)
    return a


def _rest_scale(value, n_links: int) -> np.ndarray:
    """The per-link rest-length factor as a checked (M,) array: finite and > 0, else an error naming the link."""
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidLoadsError("rest_scale", f"not convertible to float ({exc})") from None
    if arr.ndim == 0:
        arr = np.full(n_links, float(arr))
    if arr.shape != (n_links,):
        raise InvalidLoadsError("rest_scale", f"has shape {arr.shape}, expected ({n_links},): one factor per link")
    bad = ~(np.isfinite(arr) & (arr > 0))
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise InvalidLoadsError("rest_scale", f"link {i}: must be finite and > 0, got {arr[i]!r}", i)
    return arr


def _vectors(field: str, value, n: int) -> np.ndarray:
    if value is None:
        return np.zeros((n, 3))
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidLoadsError(field, f"not convertible to float ({exc})") from None
    return _checked(field, arr, (n, 3))


def _mask(field: str, value, n: int) -> np.ndarray:
    if value is None:
        return np.ones((n, 3), dtype=bool)
    arr = np.array(value)
    if arr.shape != (n, 3) or arr.dtype != bool:
        raise InvalidLoadsError(field, f"must be a boolean (N, 3) = ({n}, 3) mask, got {arr.dtype} {arr.shape}")
    return arr
