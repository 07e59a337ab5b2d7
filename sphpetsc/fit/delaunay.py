"""The rule ``delaunay``: linear interpolation on the containing Delaunay triangle.

Ties (cocircular particles: every square of a grid, a hole's ring of boundary particles)
are broken by global id, never by storage order, so the triangles are the same on any
number of ranks (:class:`DelaunayInterpolator`). 2D (triangles).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import Delaunay

from sphpetsc.fit.linear import barycentric
from sphpetsc.fit.protocol import Interpolation, Interpolator
from sphpetsc.neighbours.ties import tiebreak_offsets

__all__ = ["DelaunayInterpolator"]

_COCIRCULAR = 1e-9  # |incircle| ≤ this · L⁴: a face's four particles count as cocircular


class DelaunayInterpolator(Interpolator):
    """Linear interpolation on the containing triangle of the Delaunay triangulation.

    Cocircular particles (every square of a grid, a hole's ring of boundary particles) make
    the Delaunay triangulation ambiguous, and Qhull resolves such ties (and near-ties below
    its round-off) by the order in which it meets the particles, which depends on the local
    point set. So the triangulation is taken of the particles moved by 1e-7 of the spacing
    in a direction fixed by each particle's global id (unique for almost every face), and
    then every face whose particles are still cocircular to round-off, in the true
    positions (:data:`_COCIRCULAR`), is triangulated again as the fan from its particle of
    smallest global id (:func:`_canonical_faces`): the same triangles on any number of
    ranks. Coefficients use the true positions. A point outside the triangulated
    particles by at most one spacing (between a curved ∂D and the polygon of its boundary
    particles) is extrapolated from the triangle on the nearest hull edge; a point farther
    out is a ``ValueError``.
    """

    name = "delaunay"

    def __init__(self, points: np.ndarray, ids: np.ndarray, spacing: float, workers: int = 1,
                 bounds: tuple[float, float, float, float] | None = None):
        if len(points) < 3:
            raise ValueError("delaunay interpolation needs at least 3 particles")
        self.points = points
        self.ids = ids
        self.spacing = spacing
        self.bounds = bounds
        moved = points + 1e-7 * spacing * tiebreak_offsets(ids)
        self.tri = Delaunay(moved)
        # the triangles of a cocircular face are candidates for each other's queries
        self.simplices, self.face_of, self.face_ptr, self.face_tris = _canonical_faces(
            self.tri.simplices, self.tri.neighbors, points, ids)
        simp = self.simplices
        a, b, c = (points[simp[:, i]] for i in range(3))
        self.center, self.radius = _circumcircles(a, b, c)

    def __call__(self, q: np.ndarray) -> Interpolation:
        q = np.asarray(q, dtype=float)
        s = self.tri.find_simplex(q).astype(np.int64)
        out = np.flatnonzero(s < 0)
        if len(out):
            s[out], dist = self._nearest_hull_triangle(q[out])
            if np.any(dist > self.spacing):
                bad = q[out[np.argmax(dist)]]
                raise ValueError(
                    f"delaunay interpolation: point ({bad[0]:.6g}, {bad[1]:.6g}) lies outside "
                    "the triangulated particles (farther than one spacing)"
                )
        tied = np.flatnonzero(self.face_of[s] >= 0)
        if len(tied):
            # Qhull's triangle lies in a re-triangulated face: take the face's triangle that
            # holds q (largest smallest coordinate; the first in fan order on a tie)
            f = self.face_of[s[tied]]
            cnt = self.face_ptr[f + 1] - self.face_ptr[f]
            first = np.cumsum(cnt) - cnt
            cand = self.face_tris[np.repeat(self.face_ptr[f] - first, cnt)
                                  + np.arange(int(cnt.sum()))]
            lam, _ = barycentric(self.points[self.simplices[cand]],
                                 np.repeat(q[tied], cnt, axis=0))
            seg = np.repeat(np.arange(len(tied)), cnt)
            order = np.lexsort((-lam.min(axis=1), seg))  # stable: fan order breaks ties
            s[tied] = cand[order[first]]
        tri_idx = self.simplices[s].astype(np.int64)
        coef, _ = barycentric(self.points[tri_idx], q)
        c, r = self.center[s], self.radius[s]
        if self.bounds is None:
            reach = np.hypot(*(q - c).T) + r
        else:
            # No particle lies outside the domain's box: only the part of the circumdisk
            # inside it must be empty. Thin triangles along ∂D have huge circumdisks that
            # lie almost wholly outside; clipping keeps their reach to a few spacings.
            x0, y0, x1, y1 = self.bounds
            # half-widths of the disk within the box's horizontal and vertical bands
            dy = np.maximum(np.maximum(y0 - c[:, 1], c[:, 1] - y1), 0.0)
            dx = np.maximum(np.maximum(x0 - c[:, 0], c[:, 0] - x1), 0.0)
            wx = np.sqrt(np.maximum(r**2 - dy**2, 0.0))
            wy = np.sqrt(np.maximum(r**2 - dx**2, 0.0))
            lo = np.maximum(c - np.column_stack([wx, wy]), [x0, y0])
            hi = np.minimum(c + np.column_stack([wx, wy]), [x1, y1])
            far = np.maximum(np.abs(lo - q), np.abs(hi - q))
            reach = np.hypot(far[:, 0], far[:, 1])
        return Interpolation(tri_idx, coef, reach)

    def _nearest_hull_triangle(self, q: np.ndarray) -> np.ndarray:
        """For points outside the triangulated particles (between a curved ∂D and the
        polygon of its boundary particles): the triangle on the nearest hull edge, whose
        linear interpolant is then extrapolated (ties go to the edge of smaller ids), and
        the distance to that edge."""
        if not hasattr(self, "_hull"):
            t, j = np.nonzero(self.tri.neighbors < 0)  # edge opposite vertex j is on the hull
            simp = self.tri.simplices
            self._hull = (t.astype(np.int64), simp[t, (j + 1) % 3], simp[t, (j + 2) % 3])
        t, a, b = self._hull
        ids = self.ids
        key = np.sort(np.column_stack([ids[a], ids[b]]), axis=1)
        order = np.lexsort((key[:, 1], key[:, 0]))  # hull edges by ids, not by storage
        t, a, b = t[order], a[order], b[order]
        pa, pb = self.points[a], self.points[b]
        best = np.empty(len(q), dtype=np.int64)
        dist = np.empty(len(q))
        ab = pb - pa
        for k0 in range(0, len(q), 256):  # (256, hull edges) distances at a time
            qq = q[k0:k0 + 256, None, :]
            lam = np.clip(np.sum((qq - pa) * ab, axis=2) / np.sum(ab**2, axis=1), 0.0, 1.0)
            d2 = np.sum((qq - pa - lam[..., None] * ab) ** 2, axis=2)
            k = np.argmin(d2, axis=1)  # the first minimum: the edge of smallest ids
            best[k0:k0 + 256] = t[k]
            dist[k0:k0 + 256] = np.sqrt(d2[np.arange(len(k)), k])
        return best, dist


def _orient(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Twice the signed area of each triangle (a, b, c)."""
    return (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])


def _canonical_faces(simp: np.ndarray, neighbors: np.ndarray, points: np.ndarray,
                     ids: np.ndarray):
    """Triangulate every cocircular face of a Delaunay triangulation by global id.

    Two triangles that share an edge belong to one face when their four particles are
    cocircular to round-off in the true positions (incircle determinant, computed in id
    order so that every rank rounds alike, within ``_COCIRCULAR`` of L⁴) and form a convex
    quadrilateral; a face (a connected set of such triangles, a convex polygon) becomes the
    fan from its particle of smallest id, which depends on nothing but the face's particles.

    Returns (simplices (T, 3), face of each triangle (T,) or −1, and the faces' triangles in
    fan order as CSR ``face_ptr`` (F + 1,), ``face_tris``).
    """
    nt = len(simp)
    face_of = np.full(nt, -1, dtype=np.int64)
    none = (simp, face_of, np.zeros(1, dtype=np.int64), np.zeros(0, dtype=np.int64))
    t = np.repeat(np.arange(nt), 3)
    j = np.tile(np.arange(3), nt)
    u = neighbors.ravel().astype(np.int64)
    keep = u > t  # each interior edge once
    t, j, u = t[keep], j[keep], u[keep]
    if not len(t):
        return none
    a, b, c = simp[t, (j + 1) % 3], simp[t, (j + 2) % 3], simp[t, j]  # edge a-b, c opposite
    su = simp[u]
    d = su[np.arange(len(u)), np.argmax((su != a[:, None]) & (su != b[:, None]), axis=1)]
    quad = np.stack([a, b, c, d], axis=1)
    quad = np.take_along_axis(quad, np.argsort(ids[quad], axis=1, kind="stable"), axis=1)
    r = points[quad[:, 1:]] - points[quad[:, :1]]  # (E, 3, 2) from the smallest id
    w = np.sum(r**2, axis=2)
    det = (r[:, 0, 0] * (r[:, 1, 1] * w[:, 2] - w[:, 1] * r[:, 2, 1])
           - r[:, 0, 1] * (r[:, 1, 0] * w[:, 2] - w[:, 1] * r[:, 2, 0])
           + w[:, 0] * (r[:, 1, 0] * r[:, 2, 1] - r[:, 1, 1] * r[:, 2, 0]))
    scale = np.max(w, axis=1)  # L²
    pa, pb, pc, pd = points[a], points[b], points[c], points[d]
    o = [_orient(pa, pb, pc), _orient(pa, pb, pd), _orient(pc, pd, pa), _orient(pc, pd, pb)]
    tiny = 1e-6 * scale  # no near-flat triangle on either diagonal
    convex = (o[0] * o[1] < 0) & (o[2] * o[3] < 0) & np.all(np.abs(o) > tiny, axis=0)
    tie = convex & (np.abs(det) <= _COCIRCULAR * scale**2)
    if not tie.any():
        return none
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    graph = coo_matrix((np.ones(int(tie.sum())), (t[tie], u[tie])), shape=(nt, nt))
    _, label = connected_components(graph, directed=False)
    size = np.bincount(label)
    simp = simp.copy()
    faces: list[np.ndarray] = []
    # faces of two triangles (every square of a grid), vectorised: the diagonal from the
    # smallest id, the triangle with the smaller third id first
    pair = tie & (size[label[t]] == 2)
    q4 = np.stack([a[pair], b[pair], c[pair], d[pair]], axis=1)
    m = np.argmin(ids[q4], axis=1)
    flip = m >= 2
    e0 = np.where(flip, q4[:, 2], q4[:, 0])  # the diagonal e0-e1 holds the smallest id
    e1 = np.where(flip, q4[:, 3], q4[:, 1])
    x = np.where(flip, q4[:, 0], q4[:, 2])  # the two other corners, smaller id first
    y = np.where(flip, q4[:, 1], q4[:, 3])
    swap = ids[x] > ids[y]
    x, y = np.where(swap, y, x), np.where(swap, x, y)
    tp, up = t[pair], u[pair]
    simp[tp] = np.column_stack([e0, e1, x])
    simp[up] = np.column_stack([e0, e1, y])
    faces_pairs = np.column_stack([tp, up])
    # larger faces (a hole's ring of boundary particles): one at a time
    big = np.flatnonzero(size > 2)
    if len(big):
        inn = np.flatnonzero(np.isin(label, big))
        inn = inn[np.argsort(label[inn], kind="stable")]
        cut = np.flatnonzero(np.diff(label[inn])) + 1
        for mine in np.split(inn, cut):
            verts = np.unique(simp[mine])
            if len(verts) != len(mine) + 2:  # not a triangulated convex polygon: keep it
                continue
            verts = verts[np.argsort(ids[verts], kind="stable")]
            p = points[verts]
            ang = np.arctan2(*(p - p.mean(axis=0)).T[::-1])
            ring = np.roll(verts[np.argsort(ang, kind="stable")], 0)
            ring = np.roll(ring, -int(np.flatnonzero(ring == verts[0])[0]))
            simp[mine] = np.column_stack([np.full(len(ring) - 2, ring[0]), ring[1:-1],
                                          ring[2:]])
            faces.append(mine)
    sizes = np.r_[np.full(len(faces_pairs), 2), [len(f) for f in faces]].astype(np.int64)
    face_ptr = np.zeros(len(sizes) + 1, dtype=np.int64)
    np.cumsum(sizes, out=face_ptr[1:])
    face_tris = np.concatenate([faces_pairs.ravel(), *faces]).astype(np.int64)
    face_of[face_tris] = np.repeat(np.arange(len(sizes)), sizes)
    return simp, face_of, face_ptr, face_tris


def _circumcircles(a: np.ndarray, b: np.ndarray, c: np.ndarray):
    ba, ca = b - a, c - a
    d = 2.0 * (ba[:, 0] * ca[:, 1] - ba[:, 1] * ca[:, 0])
    nb, nc = np.sum(ba**2, axis=1), np.sum(ca**2, axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        ux = (ca[:, 1] * nb - ba[:, 1] * nc) / d
        uy = (ba[:, 0] * nc - ca[:, 0] * nb) / d
    r = np.hypot(ux, uy)
    bad = ~np.isfinite(r)
    r[bad] = np.inf  # a flat triangle: its reach is unbounded
    ux[bad] = uy[bad] = 0.0
    return a + np.column_stack([ux, uy]), r

