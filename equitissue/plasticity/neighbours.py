"""Delaunay neighbours kept from one plasticity step to the next (the candidates of eq ``link_insert``).

Insertion candidates are the Delaunay (Voronoi) neighbours of the current positions (paper,
section "Plasticity"). Between two events every particle moves a little (the re-equilibration),
so the triangulation of the last step is almost always still the Delaunay triangulation, or a
few edge flips away from it. :class:`PlanarDelaunay` keeps the last triangulation and, for new
positions, proves it is still the Delaunay triangulation or repairs it by Lawson flips:

1. every triangle is still positively oriented, and the hull polygon still strictly convex
   (then the triangulation is still a triangulation of the same point set's convex hull);
2. every interior edge is locally Delaunay (the opposite vertex of the neighbour triangle lies
   strictly outside the circumcircle); a triangulation of a convex hull that is locally
   Delaunay at every edge is the Delaunay triangulation (Delaunay's lemma), and in general
   position it is unique, so it is what Qhull would return;
3. edges that fail 2. are flipped (Lawson), their quadrilaterals' edges checked again.

Every test uses a margin relative to the local scale: a configuration within it of a
degenerate one (an almost flat triangle, four almost cocircular points, an almost straight hull
angle), an inverted triangle, a hull change, or more than ``max_flips`` flips, makes it
triangulate afresh with Qhull (:func:`equitissue.build.delaunay_links`), so the edges returned
are always those Qhull returns for the same positions (the run's trajectory is unchanged bit for
bit). Work per step: vectorised numpy over the triangles, Python only per flip.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import Delaunay, QhullError

from ..tissue import pair_keys

__all__ = ["PlanarDelaunay"]

#: Relative margin of the orientation, in-circle and hull-convexity tests.
MARGIN = 1e-9


def _orient(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Twice the signed area of triangles ``(a, b, c)`` (rows of 2D points)."""
    return (b[..., 0] - a[..., 0]) * (c[..., 1] - a[..., 1]) - (b[..., 1] - a[..., 1]) * (c[..., 0] - a[..., 0])


def _incircle(a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray) -> np.ndarray:
    """In-circle determinant: > 0 when ``d`` lies inside the circle through CCW ``a, b, c``."""
    ad, bd, cd = a - d, b - d, c - d
    la, lb, lc = (ad**2).sum(-1), (bd**2).sum(-1), (cd**2).sum(-1)
    return (la * (bd[..., 0] * cd[..., 1] - bd[..., 1] * cd[..., 0])
            - lb * (ad[..., 0] * cd[..., 1] - ad[..., 1] * cd[..., 0])
            + lc * (ad[..., 0] * bd[..., 1] - ad[..., 1] * bd[..., 0]))


class PlanarDelaunay:
    """The Delaunay triangulation of particle positions in the x-y plane, kept across small moves.

    Parameters
    ----------
    max_flips : int
        Most Lawson flips to repair a triangulation before triangulating afresh.

    Attributes
    ----------
    rebuilds, flips, kept : int
        Fresh Qhull triangulations; edge flips; calls answered from the kept triangulation.
    """

    def __init__(self, max_flips: int = 200) -> None:
        self.max_flips = int(max_flips)
        self.simplices: np.ndarray | None = None
        self.neighbors: np.ndarray | None = None
        self.rebuilds = self.flips = self.kept = 0

    # ----------------------------------------------------------- public
    def edges(self, positions: np.ndarray) -> np.ndarray:
        """All Delaunay edges of ``positions[:, :2]``, rows ``(i, j)``, ``i < j``, unique, lexicographic.

        The same array as ``equitissue.build.delaunay_links(positions, inf, dims=2)`` when Qhull's
        triangulation is the unique Delaunay triangulation (general position; otherwise this
        function uses Qhull itself).

        Parameters
        ----------
        positions : ndarray (N, 2) or (N, 3)
            Particle positions, cell sizes.

        Returns
        -------
        ndarray (E, 2) of int64
        """
        xy = np.ascontiguousarray(np.asarray(positions, dtype=float)[:, :2])
        n = len(xy)
        if n <= 3:
            i, j = np.triu_indices(n, k=1)
            return np.column_stack([i, j]).astype(np.int64)
        if self.simplices is None or self.simplices.max() >= n or not self._update(xy):
            self._triangulate(xy)
        else:
            self.kept += 1
        return self._edge_array(n)

    # ----------------------------------------------------------- internals
    def _triangulate(self, xy: np.ndarray) -> None:
        """Qhull, as :func:`equitissue.build.delaunay_links`; kept only if every point is a vertex."""
        self.rebuilds += 1
        try:
            tri = Delaunay(xy)
        except QhullError:
            tri = Delaunay(xy, qhull_options="QJ")
            self._qhull_edges(tri, len(xy))
            self.simplices = None
            return
        s, nb = tri.simplices.astype(np.int64), tri.neighbors.astype(np.int64)
        neg = _orient(xy[s[:, 0]], xy[s[:, 1]], xy[s[:, 2]]) < 0
        s[neg] = s[neg][:, [0, 2, 1]]
        nb[neg] = nb[neg][:, [0, 2, 1]]
        self._qhull_edges(tri, len(xy))
        if len(np.unique(s)) != len(xy):  # a point left out (duplicate): no incremental updates
            self.simplices = None
            return
        self.simplices, self.neighbors = s, nb

    def _qhull_edges(self, tri: Delaunay, n: int) -> None:
        """The edges exactly as :func:`equitissue.build._delaunay_pairs` reads them from Qhull."""
        indptr, indices = tri.vertex_neighbor_vertices
        i = np.repeat(np.arange(n, dtype=np.int64), np.diff(indptr))
        j = indices.astype(np.int64)
        pairs = np.column_stack([i, j])[i < j]
        keys = np.unique(pair_keys(pairs, n))
        self._edges = np.column_stack([keys // n, keys % n]).astype(np.int64)

    def _edge_array(self, n: int) -> np.ndarray:
        if self.simplices is None:
            return self._edges
        s = self.simplices
        pairs = np.concatenate([s[:, [0, 1]], s[:, [1, 2]], s[:, [2, 0]]])
        keys = np.unique(pair_keys(pairs, n))
        self._edges = np.column_stack([keys // n, keys % n]).astype(np.int64)
        return self._edges

    def _scale(self, xy: np.ndarray) -> float:
        return float(np.ptp(xy, axis=0).max()) or 1.0

    def _update(self, xy: np.ndarray) -> bool:
        """Make the kept triangulation Delaunay for ``xy``; False if Qhull must decide.

        Rounds of repairs until one changes nothing: a boundary triangle whose inner vertex
        crossed its hull edge is dropped (the vertex joins the hull), a hull vertex that turned
        reflex gets the triangle that fills its notch, and edges that are not locally Delaunay are
        flipped. Anything else (an inverted inner triangle, a test within the margin) gives up.
        """
        ops = 0
        while True:
            alive = self.simplices[:, 0] >= 0
            inverted = self._inverted(xy, alive)
            if inverted is None:
                return False
            hull = self._hull(xy, alive)
            if hull is None:
                return False
            bad = [] if len(inverted) or len(hull[1]) else self._non_delaunay(xy, np.flatnonzero(alive))
            if bad is None:
                return False
            if not (len(inverted) or len(hull[1]) or bad):
                break
            self._touched = set()
            ops += self._drop(xy, inverted, hull[0]) if len(inverted) else (
                self._fill(hull[1]) if len(hull[1]) else self._flips(xy, bad))
            if ops < 0 or ops > self.max_flips:
                return False
        self._compact()
        self.flips += ops
        return True

    def _inverted(self, xy: np.ndarray, alive: np.ndarray) -> np.ndarray | None:
        """Triangles that are clearly inverted; None if any is within the margin of flat."""
        s = self.simplices[alive]
        a, b, c = xy[s[:, 0]], xy[s[:, 1]], xy[s[:, 2]]
        edge2 = np.maximum.reduce([((b - a) ** 2).sum(1), ((c - b) ** 2).sum(1), ((a - c) ** 2).sum(1)])
        o = _orient(a, b, c)
        if np.any(np.abs(o) <= MARGIN * edge2):
            return None
        return np.flatnonzero(alive)[o < 0]

    def _hull(self, xy: np.ndarray, alive: np.ndarray):
        """``(hull vertices, reflex hull corners)``; None if the hull is not one simple polygon or
        a corner is within the margin of straight. A corner is ``(t1, k1, t2, k2)``: the triangles
        and slots of its incoming and outgoing hull edges."""
        s, nb = self.simplices, self.neighbors
        t, k = np.nonzero((nb < 0) & alive[:, None])
        u, v = s[t, (k + 1) % 3], s[t, (k + 2) % 3]  # hull edge u -> v, counter-clockwise
        n = len(xy)
        if len(np.unique(u)) != len(u):
            return None  # a vertex starts two hull edges: not a simple polygon
        at = np.full(n, -1)
        at[u] = np.arange(len(u))
        nxt = at[v]  # index of the hull edge that follows each hull edge
        if np.any(nxt < 0):
            return None
        w = v[nxt]
        turn = _orient(xy[u], xy[v], xy[w])
        size = np.maximum(((xy[v] - xy[u]) ** 2).sum(1), ((xy[w] - xy[v]) ** 2).sum(1))
        if np.any(np.abs(turn) <= MARGIN * size):
            return None
        e1, e2 = xy[v] - xy[u], xy[w] - xy[v]
        winding = np.arctan2(_orient(xy[u], xy[v], xy[w]), (e1 * e2).sum(1)).sum()
        if abs(winding - 2 * np.pi) > 1e-6:
            return None  # not one simple counter-clockwise polygon
        reflex = np.flatnonzero(turn < 0)
        corners, used = [], set()
        for i in reflex.tolist():  # independent corners this round
            j = int(nxt[i])
            if int(v[i]) in used or int(u[i]) in used or int(w[i]) in used:
                continue
            used.update((int(u[i]), int(v[i]), int(w[i])))
            corners.append((int(t[i]), int(k[i]), int(t[j]), int(k[j])))
        return np.unique(u), corners

    def _drop(self, xy: np.ndarray, inverted: np.ndarray, hull_vertices: np.ndarray) -> int:
        """Repair inverted boundary triangles; -1 if one cannot be repaired this way.

        A triangle with one hull edge whose inner vertex crossed it is dropped (the vertex joins
        the hull); an ear (two hull edges) whose tip crossed its inner edge is dropped and the tip
        inserted into the triangle it moved into (:meth:`_insert`).
        """
        s, nb = self.simplices, self.neighbors
        on_hull = set(hull_vertices.tolist())
        for t in inverted.tolist():
            slots = np.flatnonzero(nb[t] < 0)
            if len(slots) == 2:
                if not self._ear(xy, t, int(3 - slots.sum())):
                    return -1
                continue
            if len(slots) != 1 or int(s[t, slots[0]]) in on_hull:
                return -1
            k = int(slots[0])
            for j in ((k + 1) % 3, (k + 2) % 3):
                other = nb[t, j]
                if other >= 0:
                    row = nb[other]
                    row[row == t] = -1
            on_hull.add(int(s[t, k]))  # the inner vertex is a hull vertex now
            s[t] = -1
            nb[t] = -1
        return len(inverted)

    def _ear(self, xy: np.ndarray, t: int, j: int) -> bool:
        """Drop the ear ``t`` (inner edge opposite its slot ``j``) and insert its tip into the triangle beyond."""
        s, nb = self.simplices, self.neighbors
        v, x = int(s[t, j]), int(nb[t, j])
        if x < 0 or x in self._touched:
            return False
        row = nb[x]
        row[row == t] = -1
        s[t] = -1
        nb[t] = -1
        return self._insert(xy, v, x, t)

    def _insert(self, xy: np.ndarray, v: int, x: int, spare: int) -> bool:
        """Split triangle ``x`` at vertex ``v`` (strictly inside it) into three, reusing row ``spare``."""
        s, nb = self.simplices, self.neighbors
        x0, x1, x2 = (int(i) for i in s[x])
        n0, n1, n2 = (int(i) for i in nb[x])
        p = xy[v]
        size = max(float(((xy[a] - xy[b]) ** 2).sum()) for a, b in ((x0, x1), (x1, x2), (x2, x0)))
        if not all(_orient(xy[a], xy[b], p) > MARGIN * size for a, b in ((x0, x1), (x1, x2), (x2, x0))):
            return False
        b_, c_ = spare, len(s)
        s[x], nb[x] = (v, x1, x2), (n0, b_, c_)
        s[b_], nb[b_] = (x0, v, x2), (x, n1, c_)
        self.simplices = np.vstack([s, np.array([[x0, x1, v]], dtype=np.int64)])
        self.neighbors = np.vstack([nb, np.array([[x, b_, n2]], dtype=np.int64)])
        for nbr, new in ((n1, b_), (n2, c_)):
            if nbr >= 0:
                row = self.neighbors[nbr]
                row[row == x] = new
        self._touched.update((x, b_, c_))
        return True

    def _fill(self, corners: list[tuple[int, int, int, int]]) -> int:
        """Add the triangle ``(u, w, v)`` at each reflex hull corner ``u -> v -> w``."""
        s, nb = self.simplices, self.neighbors
        new_s, new_nb = [], []
        for t1, k1, t2, k2 in corners:
            u, v = s[t1, (k1 + 1) % 3], s[t1, (k1 + 2) % 3]
            w = s[t2, (k2 + 2) % 3]
            index = len(s) + len(new_s)
            new_s.append((u, w, v))
            new_nb.append((t2, t1, -1))
            nb[t1, k1] = index
            nb[t2, k2] = index
        self.simplices = np.vstack([s, np.array(new_s, dtype=np.int64)])
        self.neighbors = np.vstack([nb, np.array(new_nb, dtype=np.int64)])
        return len(corners)

    def _flips(self, xy: np.ndarray, bad: list[tuple[int, int]]) -> int:
        """Flip independent non-Delaunay edges (the next round checks again); -1 if one cannot be flipped."""
        touched: set[int] = set()
        done = 0
        for t, k in bad:
            u = int(self.neighbors[t, k])
            if t in touched or u in touched:
                continue
            if not self._flip(xy, t, k):
                return -1
            touched.update((t, u))
            done += 1
        return done

    def _compact(self) -> None:
        """Remove dropped triangles and renumber the neighbour references."""
        alive = self.simplices[:, 0] >= 0
        if alive.all():
            return
        new = np.full(len(alive) + 1, -1)
        new[np.flatnonzero(alive)] = np.arange(int(alive.sum()))
        self.simplices = self.simplices[alive]
        self.neighbors = new[self.neighbors[alive]]  # -1 maps to new[-1] = -1

    def _non_delaunay(self, xy: np.ndarray, tris: np.ndarray) -> list[tuple[int, int]] | None:
        """Interior edges of triangles ``tris`` that are not locally Delaunay, as (triangle, opposite vertex).

        None when a test is within the margin of degenerate (Qhull decides then).
        """
        tris = tris[tris >= 0]
        s, nb = self.simplices, self.neighbors
        t = np.repeat(tris, 3)
        k = np.tile(np.arange(3), len(tris))
        other = nb[t, k]
        inner = other >= 0
        t, k, other = t[inner], k[inner], other[inner]
        # the vertex of the neighbour not shared with t: the one whose opposite neighbour is t
        m = np.argmax(nb[other] == t[:, None], axis=1)
        d = xy[s[other, m]]
        a, b, c = xy[s[t, 0]], xy[s[t, 1]], xy[s[t, 2]]
        det = _incircle(a, b, c, d)
        r2 = np.maximum.reduce([((a - d) ** 2).sum(1), ((b - d) ** 2).sum(1), ((c - d) ** 2).sum(1)])
        if np.any(np.abs(det) <= MARGIN * r2 * r2):
            return None
        fail = det > 0
        return list(zip(t[fail].tolist(), k[fail].tolist(), strict=True))

    def _flips(self, xy: np.ndarray, bad: list[tuple[int, int]]) -> int:
        """Flip independent non-Delaunay edges (the next round checks again); -1 if one cannot be flipped."""
        touched: set[int] = set()
        done = 0
        for t, k in bad:
            u = int(self.neighbors[t, k])
            if t in touched or u in touched:
                continue
            if not self._flip(xy, t, k):
                return -1
            touched.update((t, u))
            done += 1
        return done

    def _compact(self) -> None:
        """Remove dropped triangles and renumber the neighbour references."""
        alive = self.simplices[:, 0] >= 0
        if alive.all():
            return
        new = np.full(len(alive) + 1, -1)
        new[np.flatnonzero(alive)] = np.arange(int(alive.sum()))
        self.simplices = self.simplices[alive]
        self.neighbors = new[self.neighbors[alive]]  # -1 maps to new[-1] = -1

    def _non_delaunay(self, xy: np.ndarray, tris: np.ndarray) -> list[tuple[int, int]] | None:
        """Interior edges of triangles ``tris`` that are not locally Delaunay, as (triangle, opposite vertex).

        None when a test is within the margin of degenerate (Qhull decides then).
        """
        tris = tris[tris >= 0]
        s, nb = self.simplices, self.neighbors
        t = np.repeat(tris, 3)
        k = np.tile(np.arange(3), len(tris))
        other = nb[t, k]
        inner = other >= 0
        t, k, other = t[inner], k[inner], other[inner]
        # the vertex of the neighbour not shared with t: the one whose opposite neighbour is t
        m = np.argmax(nb[other] == t[:, None], axis=1)
        d = xy[s[other, m]]
        a, b, c = xy[s[t, 0]], xy[s[t, 1]], xy[s[t, 2]]
        det = _incircle(a, b, c, d)
        r2 = np.maximum.reduce([((a - d) ** 2).sum(1), ((b - d) ** 2).sum(1), ((c - d) ** 2).sum(1)])
        if np.any(np.abs(det) <= MARGIN * r2 * r2):
            return None
        fail = det > 0
        return list(zip(t[fail].tolist(), k[fail].tolist(), strict=True))

    def _hull_convex(self, xy: np.ndarray) -> bool:
        """True if every hull vertex still turns strictly left (the hull polygon is strictly convex)."""
        s, nb = self.simplices, self.neighbors
        t, k = np.nonzero(nb < 0)
        u, v = s[t, (k + 1) % 3], s[t, (k + 2) % 3]  # hull edge u -> v, counter-clockwise
        nxt = np.full(len(xy), -1)
        nxt[u] = v
        w = nxt[v]
        if np.any(w < 0):
            return False
        turn = _orient(xy[u], xy[v], xy[w])
        size = np.maximum(((xy[v] - xy[u]) ** 2).sum(1), ((xy[w] - xy[v]) ** 2).sum(1))
        return bool(np.all(turn > MARGIN * size))

    def _flip(self, xy: np.ndarray, t: int, k: int) -> bool:
        """Flip the edge of triangle ``t`` opposite its vertex ``k`` (False if the quadrilateral is not convex)."""
        s, nb = self.simplices, self.neighbors
        u = int(nb[t, k])
        if u < 0:
            return False
        m = int(np.flatnonzero(nb[u] == t)[0])
        p = s[t, k]
        q, r = s[t, (k + 1) % 3], s[t, (k + 2) % 3]  # shared edge q -> r in t
        o = s[u, m]
        # neighbours across the outer edges
        n_tq = nb[t, (k + 2) % 3]  # across edge p-q in t (opposite r)
        n_tr = nb[t, (k + 1) % 3]  # across edge r-p in t (opposite q)
        mq = int(np.flatnonzero(s[u] == q)[0])
        mr = int(np.flatnonzero(s[u] == r)[0])
        n_uq = nb[u, mr]  # across edge q-o in u (opposite r)
        n_ur = nb[u, mq]  # across edge o-r in u (opposite q)
        size = max(float(((xy[o] - xy[p]) ** 2).sum()), float(((xy[q] - xy[r]) ** 2).sum()))
        if not (_orient(xy[p], xy[q], xy[o]) > MARGIN * size and _orient(xy[p], xy[o], xy[r]) > MARGIN * size):
            return False
        # new triangles: t = (p, q, o), u = (p, o, r) (the quadrilateral p, q, o, r is counter-clockwise)
        s[t] = (p, q, o)
        nb[t] = (n_uq, u, n_tq)
        s[u] = (p, o, r)
        nb[u] = (n_ur, n_tr, t)
        for nbr, old, new in ((n_tr, t, u), (n_uq, u, t)):  # edges r-p and q-o changed triangle
            if nbr >= 0:
                row = nb[nbr]
                row[row == old] = new
        return True
