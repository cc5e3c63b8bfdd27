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


def _incircle(x: np.ndarray, y: np.ndarray, a, b, c, d) -> np.ndarray:
    """In-circle determinants: > 0 when ``d`` lies inside the circle through CCW ``a, b, c`` (index arrays)."""
    adx, ady = x[a] - x[d], y[a] - y[d]
    bdx, bdy = x[b] - x[d], y[b] - y[d]
    cdx, cdy = x[c] - x[d], y[c] - y[d]
    return ((adx * adx + ady * ady) * (bdx * cdy - bdy * cdx) - (bdx * bdx + bdy * bdy) * (adx * cdy - ady * cdx)
            + (cdx * cdx + cdy * cdy) * (adx * bdy - ady * bdx)), np.maximum(
        np.maximum(adx * adx + ady * ady, bdx * bdx + bdy * bdy), cdx * cdx + cdy * cdy)


class PlanarDelaunay:
    """The Delaunay triangulation of particle positions in the x-y plane, kept across small moves.

    Parameters
    ----------
    max_flips : int
        Most repairs (flips, hull changes) per call before triangulating afresh.

    Attributes
    ----------
    rebuilds, flips, kept : int
        Fresh Qhull triangulations; repairs; calls answered from the kept triangulation.
    """

    def __init__(self, max_flips: int = 200) -> None:
        self.max_flips = int(max_flips)
        self.simplices: np.ndarray | None = None
        self.neighbors: np.ndarray | None = None
        self._edges = np.zeros((0, 2), dtype=np.int64)
        self._dirty: set[int] = set()
        self._repaired = True  # the kept triangulation changed since its edge list was made
        self.rebuilds = self.flips = self.kept = 0

    # ----------------------------------------------------------- public
    def edges(self, positions: np.ndarray) -> np.ndarray:
        """All Delaunay edges of ``positions[:, :2]``, rows ``(i, j)``, ``i < j``, unique, lexicographic.

        The same array as ``equitissue.build.delaunay_links(positions, inf, dims=2)`` (module
        docstring: whenever a test is too close to call, Qhull itself is used).

        Parameters
        ----------
        positions : ndarray (N, 2) or (N, 3)
            Particle positions, cell sizes.

        Returns
        -------
        ndarray (E, 2) of int64

        Raises
        ------
        ValueError
            ``positions`` is not (N, 2) or (N, 3) or not finite.
        """
        pts = np.asarray(positions, dtype=float)
        if pts.ndim != 2 or pts.shape[1] not in (2, 3) or not np.isfinite(pts).all():
            raise ValueError(f"positions must be finite, of shape (N, 2) or (N, 3), got shape {pts.shape}")
        xy = np.ascontiguousarray(pts[:, :2])
        n = len(xy)
        if n <= 3:
            i, j = np.triu_indices(n, k=1)
            return np.column_stack([i, j]).astype(np.int64)
        if self.simplices is None or self.simplices.max() >= n or len(self._vertices) != n or not self._update(xy):
            self._triangulate(xy)
        else:
            self.kept += 1
            if self._repaired:  # else the triangulation, and so its edge list, is the last call's
                self._edges = self._edge_array(n)
        return self._edges

    # ----------------------------------------------------------- fresh triangulations
    def _triangulate(self, xy: np.ndarray) -> None:
        """Qhull, as :func:`equitissue.build.delaunay_links`; kept only if every point is a vertex."""
        self.rebuilds += 1
        self.simplices = None
        try:
            tri = Delaunay(xy)
        except QhullError:
            self._edges = self._qhull_edges(Delaunay(xy, qhull_options="QJ"), len(xy))
            return
        self._edges = self._qhull_edges(tri, len(xy))
        s, nb = tri.simplices.astype(np.int64), tri.neighbors.astype(np.int64)
        neg = _orient(xy[s[:, 0]], xy[s[:, 1]], xy[s[:, 2]]) < 0
        s[neg] = s[neg][:, [0, 2, 1]]
        nb[neg] = nb[neg][:, [0, 2, 1]]
        self._vertices = np.unique(s)
        if len(self._vertices) == len(xy):  # else a point was left out (a duplicate): no incremental updates
            self.simplices, self.neighbors = s, nb

    @staticmethod
    def _qhull_edges(tri: Delaunay, n: int) -> np.ndarray:
        """The edges exactly as :func:`equitissue.build.delaunay_links` reads them from Qhull."""
        indptr, indices = tri.vertex_neighbor_vertices
        i = np.repeat(np.arange(n, dtype=np.int64), np.diff(indptr))
        j = indices.astype(np.int64)
        keys = np.unique(pair_keys(np.column_stack([i, j])[i < j], n))
        return np.column_stack([keys // n, keys % n]).astype(np.int64)

    def _edge_array(self, n: int) -> np.ndarray:
        """Edges of the kept triangulation, each once (hull edges, and interior edges from their lower triangle)."""
        s, nb = self.simplices, self.neighbors
        t, k = np.nonzero(nb < np.arange(len(s))[:, None])  # neighbour -1 (hull) or a lower index
        a, b = s[t, (k + 1) % 3], s[t, (k + 2) % 3]
        keys = np.sort(np.minimum(a, b) * n + np.maximum(a, b))
        return np.column_stack([keys // n, keys % n])

    # ----------------------------------------------------------- repairs
    def _update(self, xy: np.ndarray) -> bool:
        """Make the kept triangulation Delaunay for ``xy``; False if Qhull must decide.

        Rounds of repairs until one changes nothing: a boundary triangle whose inner vertex
        crossed its hull edge is dropped (the vertex joins the hull), an ear whose tip crossed
        its inner edge is dropped and the tip inserted where it went, a hull vertex that turned
        reflex gets the triangle that fills its notch, and edges that are not locally Delaunay
        are flipped. Anything else (an inverted inner triangle, a test within the margin) gives
        up. The first round tests everything; later rounds only the triangles repairs changed.
        """
        x, y = xy[:, 0], xy[:, 1]
        scope, ops = np.arange(len(self.simplices)), 0
        untested: set[int] | None = None  # triangles whose edges await the in-circle test (None: all)
        while True:
            self._dirty = set()
            inverted = self._inverted(xy, scope)
            hull = self._hull(xy)
            if inverted is None or hull is None:
                return False
            if len(inverted):
                done = self._drop(xy, inverted, hull[0])
            elif hull[1]:
                done = self._fill(hull[1])
            else:
                test = np.arange(len(self.simplices)) if untested is None else np.array(sorted(untested), np.int64)
                bad = self._non_delaunay(x, y, test, every=untested is None)
                if bad is None:
                    return False
                if not bad:
                    break
                untested = set()
                done = self._flips(xy, bad)
            ops += done
            if done < 0 or ops > self.max_flips:
                return False
            if untested is not None:
                untested |= self._dirty
            scope = np.array(sorted(self._dirty), dtype=np.int64)
        self._compact()
        self.flips += ops
        self._repaired = ops > 0
        return True

    def _inverted(self, xy: np.ndarray, scope: np.ndarray) -> np.ndarray | None:
        """Triangles of ``scope`` that are clearly inverted; None if any is within the margin of flat."""
        scope = scope[self.simplices[scope, 0] >= 0]
        s = self.simplices[scope]
        a, b, c = xy[s[:, 0]], xy[s[:, 1]], xy[s[:, 2]]
        edge2 = np.maximum(np.maximum(((b - a) ** 2).sum(1), ((c - b) ** 2).sum(1)), ((a - c) ** 2).sum(1))
        o = _orient(a, b, c)
        if np.any(np.abs(o) <= MARGIN * edge2):
            return None
        return scope[o < 0]

    def _hull(self, xy: np.ndarray):
        """``(hull vertices, reflex hull corners)``; None if the hull is not one simple polygon or
        a corner is within the margin of straight. A corner is ``(t1, k1, t2, k2)``: the triangles
        and slots of its incoming and outgoing hull edges (independent corners only)."""
        s, nb = self.simplices, self.neighbors
        t, k = np.nonzero(nb < 0)
        alive = s[t, 0] >= 0
        t, k = t[alive], k[alive]
        u, v = s[t, (k + 1) % 3], s[t, (k + 2) % 3]  # hull edge u -> v, counter-clockwise
        if len(np.unique(u)) != len(u):
            return None  # a vertex starts two hull edges: not a simple polygon
        at = np.full(len(xy), -1)
        at[u] = np.arange(len(u))
        nxt = at[v]  # the hull edge that follows each hull edge
        if np.any(nxt < 0):
            return None
        w = v[nxt]
        e1, e2 = xy[v] - xy[u], xy[w] - xy[v]
        turn = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
        size = np.maximum((e1**2).sum(1), (e2**2).sum(1))
        if np.any(np.abs(turn) <= MARGIN * size):
            return None
        if abs(np.arctan2(turn, (e1 * e2).sum(1)).sum() - 2 * np.pi) > 1e-6:
            return None  # not one simple counter-clockwise polygon
        corners, used = [], set()
        for i in np.flatnonzero(turn < 0).tolist():
            j = int(nxt[i])
            here = (int(u[i]), int(v[i]), int(w[i]))
            if used.intersection(here):
                continue
            used.update(here)
            corners.append((int(t[i]), int(k[i]), int(t[j]), int(k[j])))
        return u, corners

    def _drop(self, xy: np.ndarray, inverted: np.ndarray, hull_vertices: np.ndarray) -> int:
        """Repair inverted boundary triangles; -1 if one cannot be repaired this way.

        A triangle with one hull edge whose inner vertex crossed it is dropped (the vertex joins
        the hull); an ear (two hull edges) whose tip crossed its inner edge is dropped and the tip
        inserted into the triangle it moved into (:meth:`_insert`).
        """
        on_hull = set(hull_vertices.tolist())
        for t in inverted.tolist():
            s, nb = self.simplices, self.neighbors
            slots = np.flatnonzero(nb[t] < 0)
            if len(slots) == 2:
                if not self._ear(xy, t, int(3 - slots.sum())):
                    return -1
                continue
            if len(slots) != 1 or int(s[t, slots[0]]) in on_hull or t in self._dirty:
                return -1
            k = int(slots[0])
            for j in ((k + 1) % 3, (k + 2) % 3):
                other = nb[t, j]
                if other >= 0:
                    row = nb[other]
                    row[row == t] = -1
                    self._dirty.add(int(other))
            on_hull.add(int(s[t, k]))  # the inner vertex is a hull vertex now
            s[t] = -1
            nb[t] = -1
        return len(inverted)

    def _ear(self, xy: np.ndarray, t: int, j: int) -> bool:
        """Drop the ear ``t`` (inner edge opposite its slot ``j``) and insert its tip into the triangle beyond."""
        s, nb = self.simplices, self.neighbors
        v, x = int(s[t, j]), int(nb[t, j])
        if x < 0 or x in self._dirty or t in self._dirty:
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
        self._dirty.update((x, b_, c_))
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
            self._dirty.update((t1, t2, index))
        self.simplices = np.vstack([s, np.array(new_s, dtype=np.int64)])
        self.neighbors = np.vstack([nb, np.array(new_nb, dtype=np.int64)])
        return len(corners)

    def _non_delaunay(self, x: np.ndarray, y: np.ndarray, scope: np.ndarray,
                      every: bool = False) -> list[tuple[int, int]] | None:
        """Interior edges of the triangles ``scope`` that are not locally Delaunay, as (triangle, opposite slot).

        With ``every`` (``scope`` is every triangle) each edge is tested once.

        None when a test is within the margin of degenerate (Qhull decides then).
        """
        s, nb = self.simplices, self.neighbors
        scope = scope[s[scope, 0] >= 0]
        t = np.repeat(scope, 3)
        k = np.tile(np.arange(3), len(scope))
        other = nb[t, k]
        keep = other >= 0
        if every:
            keep &= other > t  # every edge once
        t, k, other = t[keep], k[keep], other[keep]
        m = np.argmax(nb[other] == t[:, None], axis=1)  # the neighbour's slot opposite the shared edge
        det, r2 = _incircle(x, y, s[t, 0], s[t, 1], s[t, 2], s[other, m])
        if np.any(np.abs(det) <= MARGIN * r2 * r2):
            return None
        fail = det > 0
        return list(zip(t[fail].tolist(), k[fail].tolist(), strict=True))

    def _flips(self, xy: np.ndarray, bad: list[tuple[int, int]]) -> int:
        """Flip independent non-Delaunay edges (the next round checks again); -1 if one cannot be flipped."""
        done, skipped = 0, []
        for t, k in bad:
            u = int(self.neighbors[t, k])
            if t in self._dirty or u in self._dirty:
                skipped.append(t)  # next round: tested again (it may still need a flip)
                continue
            if not self._flip(xy, t, k):
                return -1
            self._dirty.update((t, u))
            done += 1
        self._dirty.update(skipped)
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
