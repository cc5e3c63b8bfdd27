"""The tissue state: particles and the elastic links between them.

A :class:`Tissue` is a struct of numpy arrays (never one Python object per
particle or link). Particle ``i`` has a position ``positions[i]`` and an
orientation ``orientations[i]`` (rotation matrix, body to lab). Link ``l``
joins particles ``links[l, 0]`` (end A) and ``links[l, 1]`` (end B); at each
end it carries a preferred direction ``t0[l, e]`` and normal ``n0[l, e]`` in
the body frame of that end's particle (paper eqs ``rot1``, ``rot2``), a rest
length ``rest_length[l]`` (``ell`` of eq ``Fpara``) and per-link stiffnesses
``k1`` (bend, eq ``Mbend``), ``k2`` (twist, eq ``Mtorque``), ``k3`` (stretch,
eq ``Fpara``) and Bell force scale ``f_star`` (eq ``link_removal``).
Each particle also carries an integer ``cell_type`` (default 0), a label the
events of the plasticity layer can select cells by (e.g. which cells divide).
"""

from __future__ import annotations

import json
from collections.abc import Sequence

import numpy as np

from .errors import InvalidTissueError
from .mechanics.geometry import link_normal, rotation_error, unit
from .mechanics.law import LINK_PARAMETERS, STIFFNESSES

__all__ = ["MIN_LINK_LENGTH", "Tissue", "pair_keys"]

#: Links shorter than this (model length units) are rejected: their direction
#: is undefined and their bending forces diverge as ``1/d``.
MIN_LINK_LENGTH = 1e-6
#: Tolerance for orientations being rotations and t0, n0 being unit vectors.
FRAME_TOL = 1e-9



def _first(mask: np.ndarray) -> int:
    """Index of the first True along axis 0 of a (possibly multi-dim) mask."""
    flat = mask.reshape(mask.shape[0], -1).any(axis=1)
    return int(np.flatnonzero(flat)[0])


def _check_finite(field: str, a: np.ndarray) -> None:
    bad = ~np.isfinite(a)
    if bad.any():
        raise InvalidTissueError(field, "is NaN or infinite", _first(bad))


def _as_float(field: str, a, shape: tuple[int, ...] | None) -> np.ndarray:
    """``a`` as a float array of ``shape`` (None: any), finite; InvalidTissueError naming ``field`` if not."""
    try:
        out = np.array(a, dtype=float)
    except (TypeError, ValueError):
        raise InvalidTissueError(field, f"must be numbers, got {_brief(a)}") from None
    if shape is None:
        return out
    if out.shape != shape:
        raise InvalidTissueError(field, f"has shape {out.shape}, expected {shape}")
    _check_finite(field, out)
    return out


def _brief(a) -> str:
    """A short description of a bad input value for messages."""
    text = repr(a)
    return text if len(text) <= 60 else text[:57] + "..."


def _per_link(field: str, value, n_links: int, positive: bool = False) -> np.ndarray:
    arr = _as_float(field, value, None)
    if arr.ndim == 0:
        arr = np.full(n_links, float(arr))
    arr = _as_float(field, arr, (n_links,))
    bad = arr <= 0 if positive else arr < 0
    if bad.any():
        rule = "positive" if positive else "non-negative"
        i = _first(bad)
        raise InvalidTissueError(field, f"must be {rule}, got {float(arr[i])}", i)
    return arr


def _check_default_f_star(k3: np.ndarray, rest_length: np.ndarray) -> None:
    """The default ``f_star = k3 d0 / 3`` needs ``k3 > 0`` and a mean rest length ``d0 > 0``: say
    so, rather than blame ``f_star``."""
    zero = k3 == 0
    if zero.any():
        raise InvalidTissueError("k3", "is 0, so the default f_star = k3 d0 / 3 would be 0 (Bell's rule divides by "
                                       "it): give k3 > 0 or f_star explicitly", _first(zero))
    if len(rest_length) and not rest_length.mean() > 0:
        raise InvalidTissueError("rest_length", "is 0 on every link, so the cell size d0 and the default f_star = "
                                                "k3 d0 / 3 would be 0: give positive rest lengths or f_star explicitly")


def _as_cell_type(value, n_particles: int, field: str = "cell_type") -> np.ndarray:
    """``value`` as non-negative int64 labels of shape (N,) (a scalar is broadcast)."""
    arr = np.asarray(value)
    if arr.size and not np.issubdtype(arr.dtype, np.integer):
        if not np.issubdtype(arr.dtype, np.floating) or not np.all(np.isfinite(arr)) or np.any(arr != np.round(arr)):
            raise InvalidTissueError(field, f"must be integers, got {_brief(value)}")
    arr = arr.astype(np.int64)
    if arr.ndim == 0:
        arr = np.full(n_particles, int(arr), dtype=np.int64)
    if arr.shape != (n_particles,):
        raise InvalidTissueError(field, f"has shape {arr.shape}, expected ({n_particles},)")
    bad = arr < 0
    if bad.any():
        i = _first(bad)
        raise InvalidTissueError(field, f"must be non-negative, got {int(arr[i])}", i)
    return arr


def _as_links(links, n_particles: int) -> np.ndarray:
    arr = np.asarray(links)
    if arr.size == 0:
        arr = arr.reshape(0, 2)
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise InvalidTissueError("links", f"has shape {arr.shape}, expected (L, 2)")
    if not (np.issubdtype(arr.dtype, np.integer) or arr.size == 0):
        if not np.issubdtype(arr.dtype, np.floating) or np.any(arr != np.round(arr)):
            raise InvalidTissueError("links", f"must hold integer particle indices, got {arr.dtype}")
    arr = arr.astype(np.int64)
    out = (arr < 0) | (arr >= n_particles)
    if out.any():
        i = _first(out)
        raise InvalidTissueError(
            "links", f"particle index {arr[i].tolist()} out of range [0, {n_particles})", i
        )
    selfs = arr[:, 0] == arr[:, 1]
    if selfs.any():
        i = _first(selfs)
        raise InvalidTissueError("links", f"joins particle {arr[i, 0]} to itself", i)
    return arr


def _duplicate(keys: np.ndarray) -> int | None:
    """Index of the first key equal to an earlier key, or None."""
    order = np.argsort(keys, kind="stable")
    same = keys[order][1:] == keys[order][:-1]
    if not same.any():
        return None
    return int(order[1:][same].min())


def pair_keys(pairs: np.ndarray, n_particles: int) -> np.ndarray:
    """One integer per unordered particle pair: ``min(i, j) * N + max(i, j)``.

    The one encoding of pairs used everywhere (link uniqueness, sparsity
    patterns, candidate pairs of the plasticity layer); ``divmod(key, N)``
    gives the pair back with ``i < j``.

    Parameters
    ----------
    pairs : ndarray (K, 2) of int
        Particle index pairs, either order.
    n_particles : int
        N, the number of particles (the key's base).

    Returns
    -------
    ndarray (K,) of int64
        The keys.
    """
    pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    lo, hi = np.minimum(pairs[:, 0], pairs[:, 1]), np.maximum(pairs[:, 0], pairs[:, 1])
    return lo * np.int64(n_particles) + hi


class _LinkGraph:
    """The link graph of one link set and what is derived from it (:meth:`Tissue.adjacency`).

    ``derived`` may hold the components before the graph exists: carried over from the link set
    an edit started from (:func:`_components_after`).
    """

    __slots__ = ("derived", "graph", "links", "n")

    def __init__(self) -> None:
        self.n, self.links, self.graph, self.derived = 0, None, None, {}


def _first_seen_labels(labels: np.ndarray) -> np.ndarray:
    """Component labels renumbered by their lowest particle, as ``connected_components`` numbers them."""
    seen, first = np.unique(labels, return_index=True)
    order = np.empty(len(seen), dtype=labels.dtype)
    order[np.argsort(first)] = np.arange(len(seen), dtype=labels.dtype)
    out = np.empty_like(labels)
    out[:] = order[np.searchsorted(seen, labels)]
    return out


#: Most removed links whose components :func:`_components_after` derives (one scan of the links each).
_CARRIED_REMOVALS = 8


def _components_after(known: tuple[int, np.ndarray], links: np.ndarray, added: np.ndarray | None,
                      removed: np.ndarray | None) -> tuple[int, np.ndarray] | None:
    """The components after a link edit, from those before it, where that is cheap; else None.

    Added links merge components; a removed link leaves them as they were when its ends still
    share a neighbour (or another link) in the new link set. Anything else (a removal that may
    split a component, or more than :data:`_CARRIED_REMOVALS` removals, e.g. a leap window's)
    returns None, and the graph is traversed again.

    Parameters
    ----------
    known : tuple of (int, ndarray (N,))
        Components before the edit (:meth:`Tissue.components`).
    links : ndarray (L, 2)
        The links after the edit.
    added, removed : ndarray (K, 2) or None
        Particle pairs of the links added or removed.

    Returns
    -------
    tuple of (int, ndarray (N,)) or None
        As :meth:`Tissue.components` returns them, read-only.
    """
    n_comp, labels = known
    if removed is not None:
        if len(removed) > _CARRIED_REMOVALS:
            return None  # each removal scans the links: a traversal is cheaper for many
        first, second = links[:, 0], links[:, 1]
        for a, b in removed.tolist():
            near_a = np.concatenate([second[first == a], first[second == a]])
            near_b = np.concatenate([second[first == b], first[second == b]])
            if not (b in near_a or np.intersect1d(near_a, near_b).size):
                return None  # neither another link nor a common neighbour joins them
    if added is not None and len(added) and (labels[added[:, 0]] != labels[added[:, 1]]).any():
        labels = labels.copy()
        for a, b in added.tolist():
            la, lb = labels[a], labels[b]
            if la != lb:
                labels[labels == max(la, lb)] = min(la, lb)
        labels = _first_seen_labels(labels)
        n_comp = int(labels.max(initial=-1)) + 1
    labels.flags.writeable = False
    return n_comp, labels


class Tissue:
    """Particles joined by elastic beams (the paper's section "Mechanics").

    Parameters
    ----------
    positions : array_like (N, 3)
        Particle positions (model length unit: mean cell size, ~10 um).
    links : array_like (L, 2) of int
        Particle index pairs ``(A, B)``.
    orientations : array_like (N, 3, 3), optional
        Rotation matrices, body to lab. Default: identity.
    t0, n0 : array_like (L, 2, 3), optional
        Preferred direction and normal of each link in the body frame of each
        end (``[:, 0]`` belongs to ``links[:, 0]``); unit vectors. Default:
        the stress-free frames of the given positions (see
        :func:`stress_free_frames`).
    rest_length : array_like (L,), optional
        Rest length ``ell`` of each link (eq ``Fpara``), in cell sizes ``d0``.
        Default: the current link length (stress-free).
    k1, k2, k3 : float or array_like (L,)
        Bend (eq ``Mbend``), twist (eq ``Mtorque``) and stretch (eq ``Fpara``)
        stiffness, >= 0. Defaults 0.01, 0.01, 1: the paper's example
        ``k1 = k2 = 0.01 k3`` (its force unit sets ``k3 = 1``). ``k1`` and
        ``k2`` are torques (units ``k3 d0^2 = F0 d0``), ``k3`` is a force per
        length.
    f_star : float or array_like (L,), optional
        Bell force scale ``F*`` of eq ``link_removal``, > 0, an absolute force
        in model units (``k3`` times length), compared with the link's force
        as it is. Default ``F0/3`` with ``F0 = k3 d0`` and ``d0`` the mean rest
        length, i.e. ``et.force_unit(tissue) / 3`` (paper's section
        "Intercellular forces").
    cell_type : int or array_like (N,) of int, optional
        A non-negative label per particle (default 0). It has no mechanical
        meaning; events select cells by it and it follows every edit.
    normal_rule : {"sheet", "reference"}
        How stress-free normals are chosen (:func:`equitissue.geometry.link_normal`).

    Attributes
    ----------
    positions, orientations, cell_type, links, t0, n0, rest_length, k1, k2, k3, f_star : ndarray
        The validated arrays described above (per-link parameters always
        arrays of shape (L,); ``cell_type`` int64 of shape (N,)).
    link_defaults : dict
        Parameters given to new links by :meth:`add_links` when not passed
        explicitly (None where the tissue was built with per-link arrays).

    Raises
    ------
    InvalidTissueError
        Naming the field and first offending particle or link index.
    """

    #: Per-particle state fields.
    PARTICLE_FIELDS: tuple[str, ...] = ("positions", "orientations", "cell_type")
    #: Fields older saved files may lack, with the value they load with.
    OPTIONAL_FIELDS: tuple[str, ...] = ("cell_type",)
    #: Per-link geometry fields (the link's stress-free frames and rest length).
    LINK_GEOMETRY: tuple[str, ...] = ("links", "t0", "n0", "rest_length")
    #: Per-link parameter fields (declared by the link law, :mod:`equitissue.mechanics.law`).
    LINK_PARAMETERS: tuple[str, ...] = LINK_PARAMETERS
    #: Every array field, in the order they are stored.
    FIELDS: tuple[str, ...] = (*PARTICLE_FIELDS, *LINK_GEOMETRY, *LINK_PARAMETERS)
    #: The fields every stored tissue holds (:attr:`FIELDS` but the optional ones).
    REQUIRED_FIELDS: tuple[str, ...] = ("positions", "orientations", *LINK_GEOMETRY, *LINK_PARAMETERS)
    #: What a link's stiffness matrix depends on besides the particle state.
    MECHANICAL_LINK_FIELDS: tuple[str, ...] = (*LINK_GEOMETRY, *STIFFNESSES)

    def __init__(
        self,
        positions,
        links,
        orientations=None,
        t0=None,
        n0=None,
        rest_length=None,
        k1=0.01,
        k2=0.01,
        k3=1.0,
        f_star=None,
        *,
        cell_type=0,
        normal_rule: str = "sheet",
    ) -> None:
        pos = _as_float("positions", positions, None) if positions is not None else None
        if pos is None or pos.ndim != 2 or pos.shape[1] != 3:
            shape = None if pos is None else pos.shape
            raise InvalidTissueError("positions", f"has shape {shape}, expected (N, 3)")
        n = pos.shape[0]
        pos = _as_float("positions", pos, (n, 3))
        if orientations is None:
            rot = np.broadcast_to(np.eye(3), (n, 3, 3)).copy()
        else:
            rot = _as_float("orientations", orientations, (n, 3, 3))
            _check_rotations(rot)
        lk = _as_links(links, n)
        _check_unique(lk, n)
        _check_lengths(pos, lk)
        n_links = len(lk)
        self.normal_rule = normal_rule
        st0, sn0, sell = stress_free_frames(pos, rot, lk, normal_rule)
        self.positions = pos
        self.orientations = rot
        self.cell_type = _as_cell_type(cell_type, n)
        self.links = lk
        self.t0 = st0 if t0 is None else _as_unit("t0", t0, n_links)
        self.n0 = sn0 if n0 is None else _as_unit("n0", n0, n_links)
        self.rest_length = sell if rest_length is None else _per_link("rest_length", rest_length, n_links)
        self.k1 = _per_link("k1", k1, n_links)
        self.k2 = _per_link("k2", k2, n_links)
        self.k3 = _per_link("k3", k3, n_links)
        if f_star is None:
            _check_default_f_star(self.k3, self.rest_length)
            d0 = float(self.rest_length.mean()) if n_links else 1.0
            f_star = self.k3 * d0 / 3.0 if n_links else 1.0
            f_default = None if np.ndim(k3) else float(k3) * d0 / 3.0
        else:
            f_default = None if np.ndim(f_star) else float(f_star)
        self.f_star = _per_link("f_star", f_star, n_links, positive=True)
        #: Parameters given to new links by :meth:`add_links` when not passed
        #: explicitly (None where the tissue was built with per-link arrays).
        self.link_defaults = {
            "k1": None if np.ndim(k1) else float(k1),
            "k2": None if np.ndim(k2) else float(k2),
            "k3": None if np.ndim(k3) else float(k3),
            "f_star": f_default,
        }

    # ------------------------------------------------------------------ sizes
    @property
    def n_particles(self) -> int:
        """Number of particles N."""
        return self.positions.shape[0]

    @property
    def n_links(self) -> int:
        """Number of links L."""
        return self.links.shape[0]

    def __repr__(self) -> str:
        return f"Tissue(n_particles={self.n_particles}, n_links={self.n_links})"

    # ---------------------------------------------------------------- frames
    def link_vectors(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Lab-frame link geometry ``(d, tA, tB, nA, nB)``, each (L, 3).

        ``d = r_B - r_A``; ``t = R t0`` and ``n = R n0`` at each end
        (eqs ``rot1``, ``rot2``).

        Returns
        -------
        d : ndarray (L, 3)
            Link vectors ``r_B - r_A``, in cell sizes.
        tA, tB, nA, nB : ndarray (L, 3)
            Lab-frame unit preferred directions and normals at ends A and B.
        """
        a, b = self.links[:, 0], self.links[:, 1]
        d = self.positions[b] - self.positions[a]
        RA, RB = self.orientations[a], self.orientations[b]
        tA = np.einsum("lij,lj->li", RA, self.t0[:, 0])
        tB = np.einsum("lij,lj->li", RB, self.t0[:, 1])
        nA = np.einsum("lij,lj->li", RA, self.n0[:, 0])
        nB = np.einsum("lij,lj->li", RB, self.n0[:, 1])
        return d, tA, tB, nA, nB

    def link_lengths(self) -> np.ndarray:
        """Current link lengths ``|r_B - r_A|`` (L,).

        Returns
        -------
        ndarray (L,)
            Lengths in cell sizes ``d0``.
        """
        a, b = self.links[:, 0], self.links[:, 1]
        return np.linalg.norm(self.positions[b] - self.positions[a], axis=1)

    def degree(self) -> np.ndarray:
        """Number of links at each particle (N,).

        Returns
        -------
        ndarray (N,) of int
            The coordination number of each particle (0 for an isolated one).
        """
        return np.bincount(self.links.ravel(), minlength=self.n_particles)

    def adjacency(self):
        """The link graph as a symmetric sparse matrix (N, N): nonzero where two particles are linked.

        Built once per link set: the matrix is kept with a copy of the links it
        was built from and shared by copies of the tissue (:meth:`copy`) until
        the links or the number of particles differ (a comparison, not a
        rebuild, per call). Treat it as read-only.

        Returns
        -------
        scipy.sparse.csr_matrix
            Entry ``(i, j)`` counts the links between ``i`` and ``j`` (both triangles).
        """
        return self._link_graph()[0]

    def components(self) -> tuple[int, np.ndarray]:
        """Connected components of the link graph, kept with :meth:`adjacency` (per link set).

        Returns
        -------
        n_components : int
        labels : ndarray (N,) of int
            The component of each particle (read-only; components numbered as
            :func:`scipy.sparse.csgraph.connected_components` numbers them).
        """
        known = self._known_components()
        if known is not None:
            return known
        graph, kept = self._link_graph()
        from scipy.sparse.csgraph import connected_components

        n_comp, labels = connected_components(graph, directed=False)
        labels.flags.writeable = False
        kept["components"] = (int(n_comp), labels)
        return kept["components"]

    def _known_components(self) -> tuple[int, np.ndarray] | None:
        """The components if they are kept for the current link set (else None; nothing is computed)."""
        kept = self.__dict__.get("_link_graph_cache")
        if kept is None or "components" not in kept.derived or kept.links is None:
            return None
        if kept.n != self.n_particles or not np.array_equal(kept.links, self.links):
            return None
        return kept.derived["components"]

    def _link_graph(self) -> tuple:
        """The adjacency matrix and a dict of what is derived from it, both kept per link set."""
        import scipy.sparse as sp

        n = self.n_particles
        kept = self.__dict__.get("_link_graph_cache")
        current = kept is not None and kept.links is not None and kept.n == n and np.array_equal(kept.links, self.links)
        if current and kept.graph is not None:
            return kept.graph, kept.derived
        if not current and (kept is None or kept.links is not None):  # none yet, or another link set's
            kept = self.__dict__["_link_graph_cache"] = _LinkGraph()
        a, b = self.links[:, 0], self.links[:, 1]
        kept.n, kept.links = n, self.links.copy()
        kept.graph = sp.csr_matrix((np.ones(2 * len(a)), (np.r_[a, b], np.r_[b, a])), shape=(n, n))
        return kept.graph, kept.derived

    def _new_link_set(self, known: tuple[int, np.ndarray] | None = None, added: np.ndarray | None = None,
                      removed: np.ndarray | None = None) -> None:
        """Give an edited link set a new graph cache (shared by the copies made from now on).

        Parameters
        ----------
        known : tuple, optional
            The components before the edit (:meth:`_known_components`); with ``added`` or
            ``removed`` (particle pairs) the new set's components are derived from them where
            that is cheap (:func:`_components_after`), else found again when asked for.
        added, removed : ndarray (K, 2), optional
            The links the edit added or removed.
        """
        kept = self.__dict__["_link_graph_cache"] = _LinkGraph()
        after = None if known is None else _components_after(known, self.links, added, removed)
        if after is not None:
            kept.n, kept.links = self.n_particles, self.links.copy()
            kept.derived["components"] = after

    # ---------------------------------------------------------- serialisation
    def to_arrays(self, prefix: str = "tissue/") -> dict[str, np.ndarray]:
        """Every field as named arrays, plus the metadata as a JSON string array.

        The one serialisation of a tissue: the save format
        (:func:`equitissue.io.save`), checkpoints and plastic runs all store
        these arrays bit for bit.

        Parameters
        ----------
        prefix : str, default "tissue/"
            Prepended to every key (``prefix + field``, ``prefix + "meta"``).

        Returns
        -------
        dict of ndarray
            The arrays of :attr:`FIELDS` (not copied) and ``meta``: a 0-d
            string array holding ``normal_rule`` and ``link_defaults`` as JSON.
        """
        out = {prefix + k: getattr(self, k) for k in self.FIELDS}
        out[prefix + "meta"] = np.array(json.dumps({"normal_rule": self.normal_rule,
                                                    "link_defaults": self.link_defaults}))
        return out

    @classmethod
    def from_arrays(cls, arrays, prefix: str = "tissue/", *, validate: bool = True) -> Tissue:
        """The tissue :meth:`to_arrays` wrote (bit for bit).

        Parameters
        ----------
        arrays : mapping of str to ndarray
            E.g. an open ``.npz`` archive; other keys are ignored.
        prefix : str, default "tissue/"
            As given to :meth:`to_arrays`.
        validate : bool, default True
            Check every field (:meth:`validate`). Only skip it for arrays this
            process wrote itself.

        Notes
        -----
        Arrays written before a field of :attr:`OPTIONAL_FIELDS` existed load
        with its default (``cell_type`` 0 for every particle).

        Returns
        -------
        Tissue

        Raises
        ------
        InvalidTissueError
            A field is missing (naming it) or invalid (naming it and the
            first bad particle or link index).
        """
        missing = [k for k in cls.REQUIRED_FIELDS if prefix + k not in arrays]
        if missing:
            raise InvalidTissueError(missing[0], "is missing from the stored arrays")
        new = object.__new__(cls)
        for k in cls.FIELDS:
            if prefix + k in arrays:
                new.__dict__[k] = np.array(arrays[prefix + k])
        if "cell_type" not in new.__dict__:
            new.cell_type = np.zeros(len(new.positions), dtype=np.int64)
        meta = json.loads(str(arrays[prefix + "meta"])) if prefix + "meta" in arrays else {}
        new.normal_rule = meta.get("normal_rule", "sheet")
        new.link_defaults = {k: None for k in LINK_PARAMETERS} | dict(meta.get("link_defaults", {}))
        if validate:
            new.validate()
        return new

    # ---------------------------------------------------------------- copies
    def copy(self) -> Tissue:
        """A deep copy (all arrays copied).

        Returns
        -------
        Tissue
            A new tissue; editing it leaves ``self`` unchanged.
        """
        new = object.__new__(Tissue)
        # the link graph's cache is shared by copies (it is checked against the links on use), also
        # when it is filled after the copy
        self.__dict__.setdefault("_link_graph_cache", _LinkGraph())
        for key, value in self.__dict__.items():
            new.__dict__[key] = value.copy() if isinstance(value, np.ndarray | dict) else value
        return new

    def with_state(self, positions: np.ndarray, orientations: np.ndarray) -> Tissue:
        """A copy with new particle positions and orientations (links unchanged).

        Used by the solvers; values are validated for finiteness only.

        Parameters
        ----------
        positions : ndarray (N, 3)
            New particle positions, in cell sizes ``d0``.
        orientations : ndarray (N, 3, 3)
            New rotation matrices, body to lab (not re-checked for being
            rotations).

        Returns
        -------
        Tissue
            A copy of ``self`` with the new state; ``self`` is unchanged.

        Raises
        ------
        InvalidTissueError
            A shape differs from the tissue's, or a value is NaN/Inf.
        """
        new = self.copy()
        new.positions = _as_float("positions", positions, self.positions.shape)
        new.orientations = _as_float("orientations", orientations, self.orientations.shape)
        return new

    # ------------------------------------------------------------ link edits
    def add_links(
        self,
        pairs,
        *,
        k1=None,
        k2=None,
        k3=None,
        f_star=None,
    ) -> np.ndarray:
        """Insert links stress-free (paper section "Plasticity": "A new link is
        assumed to be stress free immediately after insertion").

        Rest length = current distance, ``t0``/``n0`` from the current
        positions and orientations (:func:`stress_free_frames`). The tissue is
        unchanged if anything is invalid.

        Parameters
        ----------
        pairs : array_like (K, 2) of int
            Particle pairs to link.
        k1, k2, k3, f_star : float or array_like (K,), optional
            Parameters of the new links; default ``link_defaults``. Units as
            in :class:`Tissue` (``k1``, ``k2`` in ``k3 d0^2``, ``k3`` force per
            length, ``f_star`` in ``F0``).

        Returns
        -------
        ndarray (K,)
            Indices of the new links.

        Raises
        ------
        InvalidTissueError
            For out-of-range, self, duplicate or too-short links (index counts
            within ``pairs``), or bad parameters.
        """
        new = _as_links(pairs, self.n_particles)
        keys = pair_keys(np.concatenate([self.links, new]), self.n_particles)
        dup = _duplicate(keys)
        if dup is not None:
            raise InvalidTissueError(
                "links", f"pair {new[dup - self.n_links].tolist()} is already linked", dup - self.n_links
            )
        _check_lengths(self.positions, new)
        params = {}
        for name, value in zip(LINK_PARAMETERS, (k1, k2, k3, f_star), strict=True):
            if value is None:
                value = self.link_defaults[name]
            if value is None:
                raise InvalidTissueError(name, "tissue has per-link values: pass it for new links")
            params[name] = _per_link(name, value, len(new), positive=name == "f_star")
        t0, n0, ell = stress_free_frames(self.positions, self.orientations, new, self.normal_rule)
        first = self.n_links
        known = self._known_components()
        self.links = np.concatenate([self.links, new])
        self.t0 = np.concatenate([self.t0, t0])
        self.n0 = np.concatenate([self.n0, n0])
        self.rest_length = np.concatenate([self.rest_length, ell])
        for name, value in params.items():
            setattr(self, name, np.concatenate([getattr(self, name), value]))
        self._new_link_set(known, added=new)
        return np.arange(first, self.n_links)

    def remove_links(self, indices: Sequence[int] | np.ndarray) -> None:
        """Remove links by index (paper eq ``link_removal``).

        The remaining links keep their order. The tissue is unchanged if an
        index is invalid.

        Parameters
        ----------
        indices : sequence of int or ndarray of int
            Link indices to remove, each at most once.

        Raises
        ------
        InvalidTissueError
            An index is not an integer, out of range, or given twice.
        """
        idx = np.asarray(indices).reshape(-1)
        if idx.size and not np.issubdtype(idx.dtype, np.integer):
            raise InvalidTissueError("indices", f"must be integers, got {idx.dtype}")
        idx = idx.astype(np.int64)
        bad = (idx < 0) | (idx >= self.n_links)
        if bad.any():
            i = _first(bad)
            raise InvalidTissueError("indices", f"link {idx[i]} out of range [0, {self.n_links})", i)
        if _duplicate(idx) is not None:
            i = _duplicate(idx)
            raise InvalidTissueError("indices", f"link {idx[i]} given twice", i)
        keep = np.ones(self.n_links, dtype=bool)
        keep[idx] = False
        known, removed = self._known_components(), self.links[idx]
        for name in (*self.LINK_GEOMETRY, *self.LINK_PARAMETERS):
            setattr(self, name, getattr(self, name)[keep])
        self._new_link_set(known, removed=removed)

    # -------------------------------------------------------- particle edits
    def add_particles(self, positions, orientations=None, cell_type=None) -> np.ndarray:
        """Append particles without links (cells entering the tissue, division).

        The tissue is unchanged if anything is invalid. New particles have no
        links: link them with :meth:`add_links` (a particle without links has
        no equilibrium position of its own).

        Parameters
        ----------
        positions : array_like (K, 3)
            Positions of the new particles, in cell sizes ``d0``.
        orientations : array_like (K, 3, 3), optional
            Their rotation matrices, body to lab. Default: identity.
        cell_type : int or array_like (K,) of int, optional
            Their labels (non-negative). Default 0.

        Returns
        -------
        ndarray (K,) of int
            Indices of the new particles (``N, ..., N + K - 1``).

        Raises
        ------
        InvalidTissueError
            A bad shape, a NaN/Inf, an orientation that is not a rotation or a
            negative or non-integer label, naming the field and the index
            within the given particles.
        """
        pos = _as_float("positions", positions, None)
        if pos.ndim != 2 or pos.shape[1] != 3:
            raise InvalidTissueError("positions", f"has shape {pos.shape}, expected (K, 3)")
        k = len(pos)
        pos = _as_float("positions", pos, (k, 3))
        if orientations is None:
            rot = np.broadcast_to(np.eye(3), (k, 3, 3)).copy()
        else:
            rot = _as_float("orientations", orientations, (k, 3, 3))
            _check_rotations(rot)
        types = _as_cell_type(0 if cell_type is None else cell_type, k)
        first = self.n_particles
        self.positions = np.concatenate([self.positions, pos])
        self.orientations = np.concatenate([self.orientations, rot])
        self.cell_type = np.concatenate([self.cell_type, types])
        self._new_link_set()
        return np.arange(first, self.n_particles)

    def remove_particles(self, indices: Sequence[int] | np.ndarray) -> np.ndarray:
        """Remove particles and every link touching them (extrusion, apoptosis).

        The remaining particles keep their order and are renumbered
        ``0 .. N - K - 1``; the remaining links keep their order, their
        frames, rest lengths and parameters, with their ends renumbered. The
        tissue is unchanged if an index is invalid.

        Parameters
        ----------
        indices : sequence of int or ndarray of int
            Particle indices to remove, each at most once.

        Returns
        -------
        parents : ndarray (N - K,) of int
            For each remaining particle, its index before the removal.

        Raises
        ------
        InvalidTissueError
            An index is not an integer, out of range, or given twice (naming
            its position within ``indices``).
        """
        idx = np.asarray(indices).reshape(-1)
        if idx.size and not np.issubdtype(idx.dtype, np.integer):
            raise InvalidTissueError("indices", f"must be integers, got {idx.dtype}")
        idx = idx.astype(np.int64)
        bad = (idx < 0) | (idx >= self.n_particles)
        if bad.any():
            i = _first(bad)
            raise InvalidTissueError("indices", f"particle {idx[i]} out of range [0, {self.n_particles})", i)
        dup = _duplicate(idx)
        if dup is not None:
            raise InvalidTissueError("indices", f"particle {idx[dup]} given twice", dup)
        keep = np.ones(self.n_particles, dtype=bool)
        keep[idx] = False
        parents = np.flatnonzero(keep)
        new_index = np.full(self.n_particles, -1, dtype=np.int64)
        new_index[parents] = np.arange(len(parents))
        kept_links = keep[self.links].all(axis=1)
        for name in (*self.LINK_GEOMETRY, *self.LINK_PARAMETERS):
            setattr(self, name, getattr(self, name)[kept_links])
        self.links = new_index[self.links]
        for name in self.PARTICLE_FIELDS:
            setattr(self, name, getattr(self, name)[keep])
        self._new_link_set()
        return parents

    def validate(self) -> None:
        """Check every field; raise :class:`InvalidTissueError` on the first problem.

        Checks shapes, finiteness, that orientations are rotations, that
        links are in range, unique and not too short, that ``t0``, ``n0`` are
        unit vectors and that the per-link parameters have valid signs.

        Raises
        ------
        InvalidTissueError
            Naming the field and first offending particle or link index.
        """
        n, L = self.n_particles, self.n_links
        _as_float("positions", self.positions, (n, 3))
        _as_float("orientations", self.orientations, (n, 3, 3))
        _check_rotations(self.orientations)
        self.cell_type = _as_cell_type(self.cell_type, n)
        links = _as_links(self.links, n)
        _check_unique(links, n)
        _check_lengths(self.positions, links)
        _as_unit("t0", self.t0, L)
        _as_unit("n0", self.n0, L)
        _per_link("rest_length", self.rest_length, L)
        for name in LINK_PARAMETERS:
            _per_link(name, getattr(self, name), L, positive=name == "f_star")


def _check_rotations(rot: np.ndarray) -> None:
    bad = rotation_error(rot) > FRAME_TOL
    if bad.any():
        i = _first(bad)
        err = rotation_error(rot[i])
        raise InvalidTissueError(
            "orientations", f"is not a rotation matrix (|R^T R - I| = {err:.3g} or det <= 0)", i
        )


def _check_unique(links: np.ndarray, n_particles: int) -> None:
    dup = _duplicate(pair_keys(links, n_particles))
    if dup is not None:
        raise InvalidTissueError("links", f"pair {links[dup].tolist()} appears twice", dup)


def _check_lengths(positions: np.ndarray, links: np.ndarray) -> None:
    d = np.linalg.norm(positions[links[:, 1]] - positions[links[:, 0]], axis=1)
    short = d < MIN_LINK_LENGTH
    if short.any():
        i = _first(short)
        a, b = links[i]
        raise InvalidTissueError(
            "links",
            f"particles {a} and {b} are {d[i]:.3g} apart, below MIN_LINK_LENGTH = {MIN_LINK_LENGTH}"
            " (nearly coincident particles)",
            i,
        )


def _as_unit(field: str, a, n_links: int) -> np.ndarray:
    arr = _as_float(field, a, (n_links, 2, 3))
    bad = np.abs(np.linalg.norm(arr, axis=2) - 1.0) > FRAME_TOL
    if bad.any():
        i = _first(bad)
        raise InvalidTissueError(field, "is not a unit vector", i)
    return arr


def stress_free_frames(
    positions: np.ndarray,
    orientations: np.ndarray,
    links: np.ndarray,
    normal_rule: str = "sheet",
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Body-frame ``t0``, ``n0`` and rest length making ``links`` stress free.

    ``ell = d``, ``t0_A = R_A^T u``, ``t0_B = -R_B^T u``, ``n0_A = R_A^T n``,
    ``n0_B = R_B^T n`` with ``u`` the unit vector from A to B and ``n`` a unit
    normal perpendicular to ``u`` (:func:`equitissue.geometry.link_normal`).
    Then the torques of eqs ``MA``, ``MB`` and the force of eq ``Fpara`` vanish.

    Parameters
    ----------
    positions : ndarray (N, 3)
        Particle positions, in cell sizes ``d0``.
    orientations : ndarray (N, 3, 3)
        Rotation matrices, body to lab.
    links : ndarray (L, 2) of int
        Particle index pairs ``(A, B)``.
    normal_rule : {"sheet", "reference"}, default "sheet"
        How the normal ``n`` is chosen (:func:`equitissue.geometry.link_normal`).

    Returns
    -------
    t0, n0 : ndarray (L, 2, 3)
        Body-frame unit preferred directions and normals at ends A, B.
    ell : ndarray (L,)
        Rest lengths (the current distances), in cell sizes.
    """
    a, b = links[:, 0], links[:, 1]
    u, ell = unit(positions[b] - positions[a])
    n = link_normal(u, normal_rule)
    RA_T = np.swapaxes(orientations[a], 1, 2)
    RB_T = np.swapaxes(orientations[b], 1, 2)
    t0 = np.stack([np.einsum("lij,lj->li", RA_T, u), -np.einsum("lij,lj->li", RB_T, u)], axis=1)
    n0 = np.stack([np.einsum("lij,lj->li", RA_T, n), np.einsum("lij,lj->li", RB_T, n)], axis=1)
    return t0, n0, ell
