"""Tissue builders: random sheets, Voronoi neighbours, lattices, 3D samples.

Implements the paper's section "Initial condition, connectivity": ``N``
particles placed at random in a square of side ``L = sqrt(N)`` (one cell per
unit area), no two closer than ``d_min = 0.8``; Voronoi neighbours closer
than ``d_max = 2`` are linked; all links start stress free. The paper
quotes a mean link length ``d0 ~ 1.2``; the rule as stated (also as coded
in the authors' reference implementation) gives 1.13 at N = 1000 and 1.11
for large N (`studies/bench_build.py`).

The geometry helpers (:func:`sheet_points`, :func:`delaunay_links`,
:func:`triangular_points`, ...) are pure functions returning arrays; the
builders (:func:`random_sheet`, :func:`triangular_sheet`,
:func:`random_slab`, :func:`random_ball`) hand those arrays to
:class:`~equitissue.tissue.Tissue`, whose defaults make the state stress free.

Random points come from random sequential addition (RSA): each new particle
is uniform over the region still at least ``d_min`` away from every particle
placed before it. The sampler is exact RSA made fast with a background grid
(at most one particle per cell), vectorised batches of darts and adaptive
refinement of the cells that can still accept a particle, as in maximal
Poisson-disk sampling (Ebeida et al., ACM TOG 30, 2011).
"""

from __future__ import annotations

import itertools

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import Delaunay, QhullError, cKDTree

from .tissue import Tissue, pair_keys

__all__ = [
    "ball_points",
    "delaunay_links",
    "link_lengths",
    "mean_link_length",
    "random_ball",
    "random_sheet",
    "random_slab",
    "sheet_points",
    "slab_points",
    "triangular_links",
    "triangular_points",
    "triangular_sheet",
]

#: Cost of refining one cell, in rejected darts, by dimension (measured).
_REFINE_COST = {2: 1.0, 3: 3.0}
#: Deepest refinement level (cell side ``d_min / sqrt(dim) / 2**level``).
_MAX_LEVEL = 24
#: Upper bound on darts x neighbour slots handled at once (memory).
_WORK = 1 << 22
#: Stand-in position for empty grid slots (index -1): never in conflict.
_FAR = 1e30

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


# --------------------------------------------------------------------------
# Random sequential addition on a background grid
# --------------------------------------------------------------------------
def _neighbour_offsets(dim: int) -> IntArray:
    """Cell offsets that can hold a particle closer than ``d_min`` (cell side ``d_min/sqrt(dim)``).

    Cells farther than one cell in each direction count by how far their
    nearest point lies: ``sum max(|o|-1, 0)^2 < dim`` (21 cells in 2D, 117 in 3D).
    """
    offs = np.array(list(itertools.product(range(-2, 3), repeat=dim)), dtype=np.int64)
    gap = np.maximum(np.abs(offs) - 1, 0)
    return offs[(gap**2).sum(axis=1) < dim]


class _DiskSampler:
    """Exact RSA of points >= ``d_min`` apart in the box ``[0, size)`` (or its inscribed ball)."""

    def __init__(self, size: FloatArray, d_min: float, ball: bool, capacity: int) -> None:
        self.dim = len(size)
        self.size = size
        self.d2 = d_min * d_min
        self.ball = ball
        self.side = d_min / np.sqrt(self.dim)
        self.shape = np.ceil(size / self.side).astype(np.int64)
        padded = self.shape + 4
        self.strides = np.cumprod(np.r_[padded[1:], 1][::-1])[::-1].astype(np.int64)
        self.occupant = np.full(int(np.prod(padded)), -1, dtype=np.int32)
        self.offsets = _neighbour_offsets(self.dim) @ self.strides
        self.coords = np.full((self.dim, capacity + 1), _FAR)  # column k: axis k
        self.count = 0

    # ------------------------------------------------------------ grid helpers
    def _slot(self, base: IntArray) -> IntArray:
        """Flat index of base cells (K, dim) in the padded grid."""
        return (base + 2) @ self.strides

    def _near(self, slots: IntArray) -> tuple[IntArray, IntArray]:
        """Pairs (row, particle) of each slot with the particles of its neighbour cells."""
        nb = self.occupant[slots[:, None] + self.offsets].ravel()
        flat = np.flatnonzero(nb >= 0)
        return flat // len(self.offsets), nb[flat]

    def _inside(self, x: FloatArray) -> NDArray[np.bool_]:
        """Darts inside the region."""
        if self.ball:
            r = 0.5 * self.size[0]
            return ((x - r) ** 2).sum(axis=1) < r * r
        return (x < self.size).all(axis=1)

    # ------------------------------------------------------------- cells
    def initial_cells(self) -> IntArray:
        """All base cells meeting the region, (K, dim), in C order."""
        r = 0.5 * self.size[0]
        gap2 = np.zeros(self.shape)
        for k, m in enumerate(self.shape):
            lo = np.arange(m) * self.side
            gap = np.maximum(np.maximum(lo - r, r - (lo + self.side)), 0.0) ** 2
            gap2 += gap.reshape([-1 if a == k else 1 for a in range(self.dim)])
        inside = gap2 < r * r if self.ball else np.ones(self.shape, dtype=bool)
        return np.column_stack(np.nonzero(inside)).astype(np.int64)

    def _meets_region(self, cells: IntArray, level: int) -> NDArray[np.bool_]:
        """Which cells overlap the region (box, or the ball inscribed in it)."""
        h = self.side / 2**level
        keep = np.ones(len(cells), dtype=bool)
        gap2 = np.zeros(len(cells))
        r = 0.5 * self.size[0]
        for k in range(self.dim):
            lo = cells[:, k] * h
            keep &= lo < self.size[k]
            if self.ball:
                gap2 += np.maximum(np.maximum(lo - r, r - (lo + h)), 0.0) ** 2
        return keep & (gap2 < r * r) if self.ball else keep

    def _covered(self, cells: IntArray, level: int, rows: IntArray, pid: IntArray) -> NDArray[np.bool_]:
        """Cells lying wholly inside the exclusion disc of one of their paired particles.

        The farthest point of a (clipped) cell from ``p`` is at ``|p - mid| + half``
        per axis; a disc is convex, so it covers the cell iff it holds that point.
        """
        h = self.side / 2**level
        far2 = np.zeros(len(rows))
        for k in range(self.dim):
            lo = np.minimum(cells[:, k] * h, self.size[k])
            hi = np.minimum(lo + h, self.size[k])
            far = np.abs(self.coords[k][pid] - (0.5 * (lo + hi))[rows])
            far += (0.5 * (hi - lo))[rows]
            far2 += far * far
        out = np.zeros(len(cells), dtype=bool)
        out[rows[far2 < self.d2]] = True
        return out

    def _centre_dist2(self, cells: IntArray, level: int, rows: IntArray, pid: IntArray) -> FloatArray:
        """Squared distance of each paired particle from its cell's centre."""
        h = self.side / 2**level
        d2 = np.zeros(len(rows))
        for k in range(self.dim):
            d2 += (self.coords[k][pid] - ((cells[:, k] + 0.5) * h)[rows]) ** 2
        return d2

    def refine(self, cells: IntArray, level: int) -> IntArray:
        """Split the uncovered cells of ``level`` into 2**dim children; keep the uncovered children."""
        chunk = max(1, _WORK // len(self.offsets))
        parts = [self._refine_chunk(cells[i : i + chunk], level) for i in range(0, len(cells), chunk)]
        return np.concatenate(parts) if parts else cells

    def _refine_chunk(self, cells: IntArray, level: int) -> IntArray:
        slots = self._slot(cells >> level)
        rows, pid = self._near(slots)
        keep = (self.occupant[slots] < 0) & ~self._covered(cells, level, rows, pid)
        pair = keep[rows]
        rows, pid = rows[pair], pid[pair]
        # every child has the parent's centre as a corner: only particles
        # closer than d_min to it can cover a child
        pair = self._centre_dist2(cells, level, rows, pid) < self.d2
        rows, pid = (np.cumsum(keep) - 1)[rows[pair]], pid[pair]
        kids = np.array(list(itertools.product((0, 1), repeat=self.dim)), dtype=np.int64)
        children = (2 * cells[keep][:, None, :] + kids).reshape(-1, self.dim)
        rows = (rows[:, None] * len(kids) + np.arange(len(kids))).ravel()
        covered = self._covered(children, level + 1, rows, np.repeat(pid, len(kids)))
        return children[self._meets_region(children, level + 1) & ~covered]

    # ------------------------------------------------------------- darts
    def throw(self, x: FloatArray, base: IntArray, need: int) -> int:
        """Add darts ``x`` (in order) that keep ``d_min``; stop after ``need``. Returns the count added."""
        slots = self._slot(base)
        ok = self._inside(x) & (self.occupant[slots] < 0)
        rows, pid = self._near(slots[ok])
        d2 = np.zeros(len(rows))
        for k, xk in enumerate(x[ok].T):
            d2 += (self.coords[k][pid] - xk[rows]) ** 2
        close = d2 < self.d2
        ok[np.flatnonzero(ok)[rows[close]]] = False
        idx = np.flatnonzero(ok)
        idx = idx[_sequential_winners(x[idx], np.sqrt(self.d2))][:need]
        new = np.arange(self.count, self.count + len(idx))
        self.coords[:, new] = x[idx].T
        self.occupant[slots[idx]] = new
        self.count += len(idx)
        return len(idx)

    def fill(self, n: int, rng: np.random.Generator) -> FloatArray:
        """Place particles until there are ``n`` (ValueError if the region jams first).

        Darts are thrown in batches uniformly over the current cells (a
        superset of the free region, so accepted points are uniform over it).
        Refining costs about ``_REFINE_COST`` darts per cell, so the cells are
        refined once the darts rejected at this level have cost as much
        (ski-rental rule: within a factor 2 of the best schedule).
        """
        cells, level, wasted = self.initial_cells(), 0, 0
        batch = max(1, _WORK // len(self.offsets))
        while self.count < n:
            if len(cells) == 0:
                raise _jammed(n, self.count)
            pick = cells[rng.integers(len(cells), size=min(batch, len(cells)))]
            x = (pick + rng.random(pick.shape)) * (self.side / 2**level)
            added = self.throw(x, pick >> level, n - self.count)
            wasted += len(pick) - added
            if self.count < n and wasted >= _REFINE_COST[self.dim] * len(cells):
                if level == _MAX_LEVEL:
                    if added == 0:
                        raise _jammed(n, self.count)
                    continue
                cells, level, wasted = self.refine(cells, level), level + 1, 0
        return self.coords[:, :n].T.copy()


def _sequential_winners(x: FloatArray, d_min: float) -> NDArray[np.bool_]:
    """Which darts survive when added one by one in order (each only blocked by earlier winners)."""
    pairs = cKDTree(x).query_pairs(d_min, output_type="ndarray")
    state = np.zeros(len(x), dtype=np.int8)  # 0 undecided, 1 accepted, 2 rejected
    if len(pairs) == 0:
        return np.ones(len(x), dtype=bool)
    first, second = pairs.min(axis=1), pairs.max(axis=1)
    while (state == 0).any():
        blocked = np.zeros(len(x), dtype=bool)
        blocked[second[state[first] != 2]] = True
        state[(state == 0) & ~blocked] = 1
        hit = np.zeros(len(x), dtype=bool)
        hit[second[state[first] == 1]] = True
        state[hit & (state == 0)] = 2
        live = (state[first] == 0) | (state[second] == 0)
        first, second = first[live], second[live]
    return state == 1


def _jammed(n: int, placed: int) -> ValueError:
    return ValueError(
        f"cannot place {n} particles at the requested minimum distance d_min: random "
        f"sequential addition jammed after {placed} (d_min too large for the region)"
    )


def _random_points(
    n: int, size: FloatArray, d_min: float, ball: bool, seed: int, rng: np.random.Generator | None
) -> FloatArray:
    """``n`` RSA points in the box ``[0, size)`` or its inscribed ball (see :class:`_DiskSampler`)."""
    n = _check_count(n)
    rng = np.random.default_rng(_check_seed(seed)) if rng is None else rng
    if n == 0:
        return np.zeros((0, len(size)))
    if d_min <= 0:
        return _uniform_points(n, np.asarray(size, dtype=float), ball, rng)
    return _DiskSampler(np.asarray(size, dtype=float), float(d_min), ball, n).fill(n, rng)


def _check_seed(seed) -> int:
    """``seed`` as an int; ValueError unless it is a whole number >= 0 (what numpy's generators accept)."""
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
    return int(seed)


def _check_count(n: int) -> int:
    """``n`` as an int; ValueError unless it is a non-negative whole number."""
    if int(n) != n or n < 0:
        raise ValueError(f"n must be a non-negative integer, got {n}")
    return int(n)


def _uniform_points(n: int, size: FloatArray, ball: bool, rng: np.random.Generator) -> FloatArray:
    """``n`` independent uniform points in the box ``[0, size)`` or its inscribed ball."""
    x = np.zeros((0, len(size)))
    while len(x) < n:
        y = rng.random((2 * n, len(size))) * size
        if ball:
            y = y[((y - 0.5 * size) ** 2).sum(axis=1) < (0.5 * size[0]) ** 2]
        x = np.vstack([x, y])
    return x[:n]


def _with_z(xy: FloatArray) -> FloatArray:
    return np.column_stack([xy, np.zeros(len(xy))])


# --------------------------------------------------------------------------
# Point sets
# --------------------------------------------------------------------------
def sheet_points(n: int, seed: int = 0, d_min: float = 0.8, rng: np.random.Generator | None = None) -> FloatArray:
    """Random particle positions of a flat sheet (paper, "Initial condition, connectivity").

    Parameters
    ----------
    n : int
        Number of particles.
    seed : int
        Seed of the numpy Generator (ignored when ``rng`` is given).
    d_min : float
        Minimum distance between particles, in cell sizes (paper: 0.8).
    rng : numpy.random.Generator, optional
        Random source to use instead of ``seed``.

    Returns
    -------
    (n, 3) float array
        Points in the square ``[0, L)^2`` with ``L = sqrt(n)`` (density one
        particle per unit area), ``z = 0``, no two closer than ``d_min``, by
        exact random sequential addition.

    Raises
    ------
    ValueError
        If ``n`` particles cannot be placed (``d_min`` too large: random
        sequential addition of discs jams at area fraction ~0.547, i.e.
        ``d_min`` ~ 0.83 at this density).

    Notes
    -----
    The area fraction of the exclusion discs is ``pi d_min^2 / 4 = 0.50``
    for ``d_min = 0.8``, close to jamming; see the module docstring for the
    sampler. Cost is about linear in ``n``.
    """
    side = np.sqrt(_check_count(n))
    return _with_z(_random_points(n, np.array([side, side]), d_min, False, seed, rng))


def slab_points(
    n: int,
    thickness: float = 3.0,
    seed: int = 0,
    d_min: float = 0.8,
    density: float = 1.0,
    rng: np.random.Generator | None = None,
) -> FloatArray:
    """Random particle positions of a 3D slab (3D analogue of the paper's initial condition).

    Parameters
    ----------
    n : int
        Number of particles.
    thickness : float
        Slab thickness (z extent), in cell sizes.
    seed, rng :
        As in :func:`sheet_points`.
    d_min : float
        Minimum distance between particles, in cell sizes.
    density : float
        Particles per unit volume. The default 1 keeps the paper's unit (one
        cell per unit length cubed); with ``d_min = 0.8`` the exclusion spheres
        fill ``pi d_min^3 / 6 = 0.27`` of the volume, well below the 3D RSA
        jamming fraction 0.38 (``d_min`` up to ~0.9 is satisfiable).

    Returns
    -------
    (n, 3) float array
        Points in ``[0, a)^2 x [0, thickness)`` with ``a = sqrt(n / (density * thickness))``.

    Raises
    ------
    ValueError
        ``n`` is not a non-negative integer, or the region jams before ``n``
        particles are placed (``d_min`` too large).
    """
    a = np.sqrt(_check_count(n) / (density * thickness))
    return _random_points(n, np.array([a, a, thickness]), d_min, False, seed, rng)


def ball_points(
    n: int,
    seed: int = 0,
    d_min: float = 0.8,
    density: float = 1.0,
    rng: np.random.Generator | None = None,
) -> FloatArray:
    """Random particle positions in a ball (3D analogue of the paper's initial condition).

    Parameters are as in :func:`slab_points`. The ball has radius
    ``R = (3 n / (4 pi density))^(1/3)`` and is centred at the origin.

    Parameters
    ----------
    n : int
        Number of particles.
    seed : int
        Seed of the numpy Generator (ignored when ``rng`` is given).
    d_min : float
        Minimum distance between particles, in cell sizes.
    density : float
        Particles per unit volume (cell sizes cubed).
    rng : numpy.random.Generator, optional
        Random source to use instead of ``seed``.

    Returns
    -------
    (n, 3) float array
        Points with ``|r| < R``, no two closer than ``d_min``.

    Raises
    ------
    ValueError
        ``n`` is not a non-negative integer, or the ball jams before ``n``
        particles are placed (``d_min`` too large).
    """
    r = (3.0 * _check_count(n) / (4.0 * np.pi * density)) ** (1.0 / 3.0)
    return _random_points(n, np.full(3, 2.0 * r), d_min, True, seed, rng) - r


def triangular_points(nx: int, ny: int, spacing: float = 1.0) -> FloatArray:
    """A triangular lattice of ``nx * ny`` particles, (nx*ny, 3) with ``z = 0``.

    Particle ``(i, j)`` (index ``j * nx + i``) sits at
    ``x = (i + (j % 2) / 2) * spacing``, ``y = j * spacing * sqrt(3) / 2``.

    Parameters
    ----------
    nx, ny : int
        Particles per row and number of rows.
    spacing : float, default 1
        Nearest-neighbour distance, in cell sizes.

    Returns
    -------
    (nx*ny, 3) float array
        The positions, row by row.
    """
    i, j = np.meshgrid(np.arange(nx), np.arange(ny), indexing="xy")
    x = (i + 0.5 * (j % 2)) * spacing
    y = j * spacing * np.sqrt(3.0) / 2.0
    return _with_z(np.column_stack([x.ravel(), y.ravel()]).astype(float))


def triangular_links(nx: int, ny: int) -> IntArray:
    """Nearest-neighbour links of :func:`triangular_points`, (L, 2), sorted rows.

    Each row has ``nx - 1`` links; each pair of adjacent rows ``2 nx - 1``
    (every particle of the lower row links the two particles above it,
    except the one at the end where the upper row is shifted away), so
    ``L = (nx - 1) ny + (2 nx - 1)(ny - 1)``.

    Parameters
    ----------
    nx, ny : int
        Particles per row and number of rows, as in :func:`triangular_points`.

    Returns
    -------
    (L, 2) int64 array
        Pairs ``(i, j)`` with ``i < j``, each once, rows in lexicographic order.
    """
    idx = np.arange(nx * ny).reshape(ny, nx)
    pairs = [np.column_stack([idx[:, :-1].ravel(), idx[:, 1:].ravel()])]
    even, odd = idx[0:-1:2], idx[1:-1:2]
    above_even, above_odd = idx[1::2], idx[2::2]
    pairs += [np.column_stack([even.ravel(), above_even.ravel()])]
    pairs += [np.column_stack([even[:, 1:].ravel(), above_even[:, :-1].ravel()])]
    pairs += [np.column_stack([odd.ravel(), above_odd.ravel()])]
    pairs += [np.column_stack([odd[:, :-1].ravel(), above_odd[:, 1:].ravel()])]
    return _sorted_pairs(np.vstack(pairs).astype(np.int64), nx * ny)


# --------------------------------------------------------------------------
# Links
# --------------------------------------------------------------------------
def _sorted_pairs(pairs: IntArray, n: int) -> IntArray:
    """Rows ``(i, j)`` with ``i < j``, unique, in lexicographic order."""
    keys = np.unique(pair_keys(pairs, max(n, 1)))
    return np.column_stack([keys // max(n, 1), keys % max(n, 1)]).astype(np.int64)


def link_lengths(positions: ArrayLike, links: ArrayLike) -> FloatArray:
    """Lengths ``|r_j - r_i|`` of links ``(i, j)``, (L,).

    Parameters
    ----------
    positions : array_like (N, 2) or (N, 3)
        Particle positions, in cell sizes.
    links : array_like (L, 2) of int
        Particle index pairs.

    Returns
    -------
    (L,) float array
        Link lengths, in the units of ``positions``.
    """
    pos = np.asarray(positions, dtype=float)
    lk = np.asarray(links, dtype=np.int64).reshape(-1, 2)
    return np.linalg.norm(pos[lk[:, 1]] - pos[lk[:, 0]], axis=1)


def mean_link_length(positions: ArrayLike, links: ArrayLike) -> float:
    """Mean link length (the paper's ``d0``; ~1.2 for its initial condition). NaN without links.

    Parameters
    ----------
    positions : array_like (N, 2) or (N, 3)
        Particle positions, in cell sizes.
    links : array_like (L, 2) of int
        Particle index pairs.

    Returns
    -------
    float
        Mean of :func:`link_lengths`, or NaN if ``links`` is empty.
    """
    d = link_lengths(positions, links)
    return float(d.mean()) if len(d) else float("nan")


def delaunay_links(points: ArrayLike, d_max: float = 2.0, dims: int | None = None) -> IntArray:
    """Links between Voronoi (Delaunay) neighbours closer than ``d_max``.

    Paper, "Initial condition, connectivity": particles that are Voronoi
    neighbours are linked when their distance is less than ``d_max = 2``.

    Parameters
    ----------
    points : array_like (N, 2) or (N, 3)
        Particle positions.
    d_max : float
        Only neighbours strictly closer than this (full 3D distance) are linked.
    dims : {None, 2, 3}
        Triangulate in ``x, y`` (2) or in 3D (3). Default: 2 for a planar set
        (two columns, or all ``z`` equal), else 3. A sheet that has bent out
        of its plane keeps its in-plane neighbours with ``dims=2`` (as the
        authors' reference code does in 2D).

    Returns
    -------
    (L, 2) int64 array
        Pairs ``(i, j)`` with ``i < j``, each once, rows in lexicographic order.

    Raises
    ------
    ValueError
        ``points`` is not (N, 2) or (N, 3), or ``dims`` is not 2 or 3 (or
        exceeds the number of columns).

    Notes
    -----
    Input that Qhull finds degenerate (e.g. all points on a line) is
    triangulated again with joggled coordinates (Qhull option ``QJ``).
    """
    pts = np.asarray(points, dtype=float)
    if pts.ndim != 2 or pts.shape[1] not in (2, 3):
        raise ValueError(f"points must have shape (N, 2) or (N, 3), got {pts.shape}")
    if dims is None:
        dims = 2 if pts.shape[1] == 2 or (len(pts) and np.ptp(pts[:, 2]) == 0.0) else 3
    if dims not in (2, 3) or dims > pts.shape[1]:
        raise ValueError(f"dims must be 2 or 3 (at most the number of columns), got {dims}")
    pairs = _delaunay_pairs(pts[:, :dims])
    pairs = pairs[link_lengths(pts, pairs) < d_max]
    return _sorted_pairs(pairs, len(pts))


def _delaunay_pairs(pts: FloatArray) -> IntArray:
    """All Delaunay edges (i, j), i < j; all pairs when there are too few points to triangulate."""
    n, dim = pts.shape
    if n <= dim + 1:
        i, j = np.triu_indices(n, k=1)
        return np.column_stack([i, j]).astype(np.int64)
    try:
        tri = Delaunay(pts)
    except QhullError:
        tri = Delaunay(pts, qhull_options="QJ")
    indptr, indices = tri.vertex_neighbor_vertices
    i = np.repeat(np.arange(n, dtype=np.int64), np.diff(indptr))
    j = indices.astype(np.int64)
    return np.column_stack([i, j])[i < j]


# --------------------------------------------------------------------------
# Builders
# --------------------------------------------------------------------------
def random_sheet(
    n: int,
    seed: int = 0,
    d_min: float = 0.8,
    d_max: float = 2.0,
    k1: float | ArrayLike = 0.01,
    k2: float | ArrayLike = 0.01,
    k3: float | ArrayLike = 1.0,
    f_star: float | ArrayLike | None = None,
) -> Tissue:
    """The paper's initial condition: a stress-free random sheet ("Initial condition, connectivity").

    ``n`` particles from :func:`sheet_points` (square of side ``sqrt(n)``,
    ``d_min`` apart), linked by :func:`delaunay_links` (Voronoi neighbours
    closer than ``d_max``). All particles are kept, also any left without
    links. Rest lengths, preferred directions and normals are those of the
    initial positions, so no force or torque acts.

    Parameters
    ----------
    n : int
        Number of particles (the square has side ``L = sqrt(n)``, in cell
        sizes).
    seed : int, default 0
        Seed of the point sampler.
    d_min : float, default 0.8
        Minimum distance between particles, in cell sizes.
    d_max : float, default 2
        Voronoi neighbours closer than this are linked, in cell sizes.
    k1, k2, k3, f_star :
        Passed to :class:`~equitissue.tissue.Tissue`; ``f_star=None`` means
        ``F0 / 3 = k3 d0 / 3`` with ``d0`` the mean link length. ``k1``,
        ``k2`` (default 0.01) in ``k3 d0^2``, ``k3`` (default 1) force per
        length, ``f_star`` in ``F0``.

    Returns
    -------
    Tissue
        The stress-free sheet (z = 0).

    Raises
    ------
    ValueError
        ``n`` is invalid or the particles cannot be placed ``d_min`` apart.
    InvalidTissueError
        Invalid link parameters.
    """
    pos = sheet_points(n, seed=seed, d_min=d_min)
    return Tissue(pos, delaunay_links(pos, d_max), k1=k1, k2=k2, k3=k3, f_star=f_star)


def triangular_sheet(
    nx: int,
    ny: int,
    spacing: float = 1.0,
    k1: float | ArrayLike = 0.01,
    k2: float | ArrayLike = 0.01,
    k3: float | ArrayLike = 1.0,
    f_star: float | ArrayLike | None = None,
) -> Tissue:
    """A stress-free regular triangular sheet, for analytic checks.

    Positions from :func:`triangular_points`, nearest-neighbour links from
    :func:`triangular_links` (all of length ``spacing``).

    Parameters
    ----------
    nx, ny : int
        Particles per row and number of rows.
    spacing : float, default 1
        Nearest-neighbour distance (every rest length), in cell sizes.
    k1, k2 : float or array_like (L,), default 0.01
        Bend (eq ``Mbend``) and twist (eq ``Mtorque``) stiffness of every
        link, in ``k3 d0^2``.
    k3 : float or array_like (L,), default 1
        Stretch stiffness (eq ``Fpara``), force per length; the paper's force
        unit ``F0 = k3 d0`` lets it set ``k3 = 1``.
    f_star : float or array_like (L,), optional
        Bell force scale ``F*`` of eq ``link_removal``, in ``F0``; ``None``
        means ``F0 / 3 = k3 d0 / 3`` with ``d0`` the mean link length.

    Returns
    -------
    Tissue
        The stress-free lattice (z = 0).

    Raises
    ------
    InvalidTissueError
        Invalid link parameters (e.g. negative stiffness).
    """
    pos = triangular_points(nx, ny, spacing)
    return Tissue(pos, triangular_links(nx, ny), k1=k1, k2=k2, k3=k3, f_star=f_star)


def random_slab(
    n: int,
    thickness: float = 3.0,
    seed: int = 0,
    d_min: float = 0.8,
    d_max: float = 2.0,
    k1: float | ArrayLike = 0.01,
    k2: float | ArrayLike = 0.01,
    k3: float | ArrayLike = 1.0,
    f_star: float | ArrayLike | None = None,
    density: float = 1.0,
) -> Tissue:
    """A stress-free random 3D slab: :func:`slab_points` linked by 3D :func:`delaunay_links`.

    The paper's 2D rule carried to 3D: particles ``d_min`` apart at
    ``density`` per unit volume, Delaunay neighbours closer than ``d_max``
    linked, all links stress free.

    Parameters
    ----------
    n : int
        Number of particles.
    thickness : float, default 3
        Slab thickness (z extent), in cell sizes.
    seed : int, default 0
        Seed of the point sampler.
    d_min : float, default 0.8
        Minimum distance between particles, in cell sizes.
    d_max : float, default 2
        Delaunay neighbours closer than this are linked, in cell sizes.
    k1, k2 : float or array_like (L,), default 0.01
        Bend (eq ``Mbend``) and twist (eq ``Mtorque``) stiffness of every
        link, in ``k3 d0^2``.
    k3 : float or array_like (L,), default 1
        Stretch stiffness (eq ``Fpara``), force per length; the paper's force
        unit ``F0 = k3 d0`` lets it set ``k3 = 1``.
    f_star : float or array_like (L,), optional
        Bell force scale ``F*`` of eq ``link_removal``, in ``F0``; ``None``
        means ``F0 / 3 = k3 d0 / 3`` with ``d0`` the mean link length.
    density : float, default 1
        Particles per unit volume (cell sizes cubed).

    Returns
    -------
    Tissue
        The stress-free slab.

    Raises
    ------
    ValueError
        ``n`` is invalid or the particles cannot be placed ``d_min`` apart.
    InvalidTissueError
        Invalid link parameters.
    """
    pos = slab_points(n, thickness, seed=seed, d_min=d_min, density=density)
    return Tissue(pos, delaunay_links(pos, d_max), k1=k1, k2=k2, k3=k3, f_star=f_star)


def random_ball(
    n: int,
    seed: int = 0,
    d_min: float = 0.8,
    d_max: float = 2.0,
    k1: float | ArrayLike = 0.01,
    k2: float | ArrayLike = 0.01,
    k3: float | ArrayLike = 1.0,
    f_star: float | ArrayLike | None = None,
    density: float = 1.0,
) -> Tissue:
    """A stress-free random ball: :func:`ball_points` linked by 3D :func:`delaunay_links`.

    Parameters
    ----------
    n : int
        Number of particles (radius ``R = (3 n / (4 pi density))^(1/3)``,
        centred at the origin).
    seed : int, default 0
        Seed of the point sampler.
    d_min : float, default 0.8
        Minimum distance between particles, in cell sizes.
    d_max : float, default 2
        Delaunay neighbours closer than this are linked, in cell sizes.
    k1, k2 : float or array_like (L,), default 0.01
        Bend (eq ``Mbend``) and twist (eq ``Mtorque``) stiffness of every
        link, in ``k3 d0^2``.
    k3 : float or array_like (L,), default 1
        Stretch stiffness (eq ``Fpara``), force per length; the paper's force
        unit ``F0 = k3 d0`` lets it set ``k3 = 1``.
    f_star : float or array_like (L,), optional
        Bell force scale ``F*`` of eq ``link_removal``, in ``F0``; ``None``
        means ``F0 / 3 = k3 d0 / 3`` with ``d0`` the mean link length.
    density : float, default 1
        Particles per unit volume (cell sizes cubed).

    Returns
    -------
    Tissue
        The stress-free ball.

    Raises
    ------
    ValueError
        ``n`` is invalid or the particles cannot be placed ``d_min`` apart.
    InvalidTissueError
        Invalid link parameters.
    """
    pos = ball_points(n, seed=seed, d_min=d_min, density=density)
    return Tissue(pos, delaunay_links(pos, d_max), k1=k1, k2=k2, k3=k3, f_star=f_star)
