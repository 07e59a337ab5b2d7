"""Values at quadrature points as combinations of particle values (METHOD.md eqs. 15–18).

Every rule answers the same question — *quadrature point q is Σ_m c_m u_m over these
particles m* — in one shape: for Q query points, ``indices (Q, M)`` into the source
particles and ``coefficients (Q, M)`` (M = 3 for the linear rules, k for least squares).
Each rule also reports ``reach (Q,)``: a radius around q such that a caller that holds
all particles within ``reach`` of q gets the same answer as one holding every particle;
the parallel layer uses this to size its halo.

Ties (equidistant particles, cocircular Delaunay vertices, both common on a grid) are
broken by global particle id, never by storage order, so the answer does not depend on
how particles are distributed over ranks.

Rules
-----
``nearest3``
    The paper's rule: the three particles nearest to q, barycentric (linear Lagrange)
    coefficients of eqs. (16)–(18). If the three are collinear (zero-area triangle), the
    third is replaced by the next-nearest particle that is not collinear with the first two
    (among the 8 nearest); if all 8 are collinear a ``ValueError`` is raised. The point
    need not lie in the triangle: then the rule extrapolates (coefficients < 0).
``delaunay``
    The triangle of the Delaunay triangulation of all particles that contains q.
``lsq``
    A least-squares polynomial of total degree ``DEGREES`` (1 to 7) fitted to the k nearest
    particles, evaluated at q, on monomials centred at q and scaled by the distance of the
    k-th neighbour; its reach is that distance. Degrees ≤ 4 solve the normal equations by
    Cholesky, degrees ≥ 5 (whose Gram matrix squares a condition number that is already
    large) use a Householder QR of the Vandermonde matrix. The search and the fits are
    vectorised over batches of queries (see :class:`LeastSquaresInterpolator`).
``lsqp``, ``lsqpa``
    One least-squares fit per particle (the centre of :meth:`around`'s queries) to its k
    nearest, evaluated at all its quadrature points; ``lsqpa`` anchors it at the particle
    (see :class:`PerParticleLeastSquares`). The per-node ``lsq`` is the paper's reading.

The least-squares rules run through the compiled kernel (:mod:`sphpetsc.fit.compiled`, numba)
when it imports, and through the numpy code here otherwise; ``SPHPETSC_KERNEL=numpy`` (or
``make_interpolator(..., backend="numpy")``) forces the numpy path, the reference.
"""

from __future__ import annotations

import time
from typing import NamedTuple

import numpy as np
from scipy.spatial import Delaunay, cKDTree

__all__ = [
    "BACKENDS",
    "DEGREES",
    "FITS",
    "INTERPOLATIONS",
    "LEAST_SQUARES",
    "DelaunayInterpolator",
    "Interpolation",
    "LeastSquaresInterpolator",
    "Nearest3Interpolator",
    "PerParticleLeastSquares",
    "barycentric",
    "grouped_queries",
    "make_interpolator",
    "n_monomials",
]

INTERPOLATIONS = ("nearest3", "delaunay", "lsq", "lsqp", "lsqpa")
#: The least-squares rules: they take ``degree`` and ``neighbours``.
LEAST_SQUARES = ("lsq", "lsqp", "lsqpa")
#: Implementations of the least-squares rules: ``numba`` (compiled, :mod:`sphpetsc.fit.compiled`),
#: ``numpy`` (vectorised, the reference), ``auto`` (numba when it imports). The default is
#: the environment variable ``SPHPETSC_KERNEL``, else ``auto``.
BACKENDS = ("auto", "numba", "numpy")
#: Polynomial degrees the least-squares rule accepts.
DEGREES = (1, 2, 3, 4, 5, 6, 7)
#: How a least-squares fit is solved: normal equations by Cholesky, or Householder QR.
FITS = ("cholesky", "qr")
_RANK = 1e-10  # lsqp: V is rank deficient when some |R_jj| < _RANK · ‖V_j‖ (QR of V)
_LIMIT = 1e6  # Σ|c| above this: a near-singular stencil
#: lsqp: a centre whose fit has a Lebesgue constant max_q Σ_m |c_m(q)| above the scheme's
#: bound at its quadrature nodes is refitted to more neighbours, at most this many times,
#: and the last fit kept (docs/particle_sets.md)
LEBESGUE_ROUNDS = 3
_EXACTNESS = 1e-4  # max_α |Σ_m c_m z_m^α − δ_α0| above this: V rank deficient
_QR_FROM = 5  # the default fit is QR from this degree on, Cholesky below it
_EXTRA = 8  # extra candidates so that a tie at the k-th distance is resolved by id
_CHUNK = 1 << 15  # queries per vectorised batch (bounds temporary memory)


class Interpolation(NamedTuple):
    """Interpolation of Q query points from source particles."""

    indices: np.ndarray  #: (Q, M) int64 indices into the source particles
    coefficients: np.ndarray  #: (Q, M) float64, each row sums to 1
    reach: np.ndarray  #: (Q,) radius around each query that the answer depends on


def n_monomials(degree: int) -> int:
    """Number of monomials of total degree ≤ ``degree`` in two variables."""
    return (degree + 1) * (degree + 2) // 2


def barycentric(tri: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Barycentric coordinates of points q (Q, 2) in triangles tri (Q, 3, 2).

    Returns the coordinates (Q, 3) and twice the signed area (Q,) (zero: degenerate).
    """
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    v0, v1, vq = b - a, c - a, q - a
    det = v0[:, 0] * v1[:, 1] - v0[:, 1] * v1[:, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        lb = (vq[:, 0] * v1[:, 1] - vq[:, 1] * v1[:, 0]) / det
        lc = (v0[:, 0] * vq[:, 1] - v0[:, 1] * vq[:, 0]) / det
    return np.column_stack([1.0 - lb - lc, lb, lc]), det


def grouped_queries(centres: np.ndarray, q: np.ndarray, valid: np.ndarray | None):
    """The arguments of an ``around(centres, q, valid)`` call in one form: centres (M, 2),
    q (M, P, 2) and valid (M, P) (all True if omitted), C-contiguous float64 / bool."""
    centres = np.ascontiguousarray(centres, dtype=np.float64).reshape(-1, 2)
    q = np.ascontiguousarray(q, dtype=np.float64).reshape(len(centres), -1, 2)
    valid = (np.ones(q.shape[:2], dtype=bool) if valid is None
             else np.ascontiguousarray(valid, dtype=bool).reshape(q.shape[:2]))
    return centres, q, valid


def _sorted_neighbours(tree: cKDTree, ids: np.ndarray, q: np.ndarray, k: int, workers: int,
                       owner=None):
    """The k nearest source particles of each query, ties broken by global id.

    Returns (indices (Q, k), squared distances (Q, k), reach (Q,)). The time spent is added
    to ``owner.search_seconds`` (the neighbour-search share of a stencil).
    """
    t0 = time.perf_counter()
    kk = min(k + _EXTRA, tree.n)
    dist, idx = tree.query(q, k=kk, workers=workers)
    if kk == 1:
        dist, idx = dist[:, None], idx[:, None]
    # recompute squared distances here: the same bits on every rank for the same points
    d2 = np.sum((tree.data[idx] - q[:, None, :]) ** 2, axis=2)
    order = np.lexsort((ids[idx], d2), axis=-1)[:, :k]
    idx = np.take_along_axis(idx, order, axis=1)
    d2 = np.take_along_axis(d2, order, axis=1)
    if owner is not None:
        owner.search_seconds += time.perf_counter() - t0
    return idx, d2, dist[:, -1]


class Nearest3Interpolator:
    """The paper's rule: linear interpolation on the three nearest particles."""

    name = "nearest3"
    search_seconds = 0.0

    def __init__(self, points: np.ndarray, ids: np.ndarray, workers: int = 1):
        if len(points) < 3:
            raise ValueError("nearest3 interpolation needs at least 3 particles")
        self.points, self.ids, self.workers = points, ids, workers
        self.tree = cKDTree(points)

    def __call__(self, q: np.ndarray) -> Interpolation:
        q = np.asarray(q, dtype=float)
        kk = min(8, len(self.points))
        idx, d2, reach = _sorted_neighbours(self.tree, self.ids, q, kk, self.workers, self)
        pts = self.points[idx]  # (Q, kk, 2)
        e = pts[:, 1] - pts[:, 0]
        f = pts[:, 2:] - pts[:, :1]
        cross = np.abs(e[:, None, 0] * f[..., 1] - e[:, None, 1] * f[..., 0])
        scale = np.maximum(d2[:, 1:2], d2[:, 2:]) + np.sum(e**2, axis=1)[:, None]
        ok = cross > 1e-10 * scale  # the third point makes a non-degenerate triangle
        if not np.all(ok.any(axis=1)):
            bad = q[~ok.any(axis=1)][0]
            raise ValueError(
                f"nearest3 interpolation: the 8 particles nearest to ({bad[0]:.6g}, "
                f"{bad[1]:.6g}) are collinear; use interpolation 'delaunay' or 'lsq'"
            )
        third = 2 + np.argmax(ok, axis=1)
        rows = np.arange(len(q))
        tri_idx = np.column_stack([idx[:, 0], idx[:, 1], idx[rows, third]])
        coef, _ = barycentric(self.points[tri_idx], q)
        return Interpolation(tri_idx.astype(np.int64), coef, reach)


def _tiebreak_offsets(ids: np.ndarray) -> np.ndarray:
    """A fixed pseudo-random offset in [−½, ½)² per global id (splitmix64 hash)."""
    z = ids.astype(np.uint64) + np.uint64(0x9E3779B97F4A7C15)
    with np.errstate(over="ignore"):
        z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
        z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
        z = z ^ (z >> np.uint64(31))
    lo = (z & np.uint64(0xFFFFFFFF)).astype(np.float64) / 2.0**32 - 0.5
    hi = (z >> np.uint64(32)).astype(np.float64) / 2.0**32 - 0.5
    return np.column_stack([lo, hi])


_COCIRCULAR = 1e-9  # |incircle| ≤ this · L⁴: a face's four particles count as cocircular


class DelaunayInterpolator:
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
    search_seconds = 0.0

    def __init__(self, points: np.ndarray, ids: np.ndarray, spacing: float, workers: int = 1,
                 bounds: tuple[float, float, float, float] | None = None):
        if len(points) < 3:
            raise ValueError("delaunay interpolation needs at least 3 particles")
        self.points = points
        self.ids = ids
        self.spacing = spacing
        self.bounds = bounds
        moved = points + 1e-7 * spacing * _tiebreak_offsets(ids)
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


def _monomial_exponents(degree: int) -> np.ndarray:
    return np.array([(d - j, j) for d in range(degree + 1) for j in range(d + 1)])


def _monomial_index(a: int, b: int) -> int:
    """Position of x^a y^b in :func:`_monomial_exponents` order (by degree, then by b)."""
    d = a + b
    return d * (d + 1) // 2 + b


_FAR = 1e150  # coordinate of the padding "particle": d² ≈ 1e300, finite (sorts last)
_BETA = 1.2  # candidate radius: query offset + β · (estimated k-th neighbour distance)
_CENTRES = 256  # centres per vectorised batch of the search (bounds temporary memory)
_FIT_CHUNK = 2048  # queries per vectorised batch of the fit
_MAX_CANDIDATES = 512  # a denser candidate disk goes to the KD-tree path instead
_OCCUPANCY = 0.5  # mean particles per cell of the cell index


class _CellIndex:
    """The source particles binned into square cells, sorted by cell (row-major).

    It serves candidate sets: every particle within a radius R of a centre, gathered
    one cell row at a time (the cells of a row are contiguous in cell order), and a local
    density from a summed-area table of the cell counts. The cell size and the densities
    only decide how much is gathered; the caller checks every answer against the radius
    actually gathered, so they never change a result.
    """

    def __init__(self, points: np.ndarray, k: int = 20, occupancy: float | None = None):
        occupancy = _OCCUPANCY if occupancy is None else occupancy
        n = len(points)
        lo = points.min(axis=0)
        ext = points.max(axis=0) - lo
        cell = float(np.sqrt(occupancy * ext[0] * ext[1] / n))
        # never more than O(n) cells, even for particles on a line or in one point
        cell = max(cell, float(ext.max()) / (4.0 * n), 1e-300)
        self.lo, self.cell = lo, cell
        self.ncx = int(ext[0] / cell) + 1
        self.ncy = int(ext[1] / cell) + 1
        cx, cy = self._cell_of(points)
        key = cy * self.ncx + cx
        order = np.argsort(key, kind="stable")
        counts = np.bincount(key, minlength=self.ncx * self.ncy)
        self.start = np.zeros(len(counts) + 1, dtype=np.int64)
        np.cumsum(counts, out=self.start[1:])
        self.sat = np.zeros((self.ncy + 1, self.ncx + 1))
        self.sat[1:, 1:] = counts.reshape(self.ncy, self.ncx).cumsum(axis=0).cumsum(axis=1)
        self.order = order
        # density blocks of (2a+1)² cells hold about 4k particles at uniform density
        self.block = max(1, round(float(np.sqrt(k / max(occupancy, 1e-12)))))
        # rounding allowance of the gathered radius (coordinates far from the origin)
        self.slack = 1e-12 * float(np.abs(points).max() + ext.max())

    def _cell_of(self, p: np.ndarray):
        cx = np.clip(np.floor((p[:, 0] - self.lo[0]) / self.cell), 0, self.ncx - 1)
        cy = np.clip(np.floor((p[:, 1] - self.lo[1]) / self.cell), 0, self.ncy - 1)
        return cx.astype(np.int64), cy.astype(np.int64)

    def kth_distance(self, c: np.ndarray, k: int) -> np.ndarray:
        """Estimated distance of the k-th nearest particle of each point of ``c``, from the
        particle count in a block of cells around it (inf where the block is empty)."""
        cx, cy = self._cell_of(c)
        a = self.block
        x0 = np.clip(cx - a, 0, self.ncx)
        x1 = np.clip(cx + a + 1, 0, self.ncx)
        y0 = np.clip(cy - a, 0, self.ncy)
        y1 = np.clip(cy + a + 1, 0, self.ncy)
        s = self.sat
        count = s[y1, x1] - s[y0, x1] - s[y1, x0] + s[y0, x0]
        area = ((2 * a + 1) * self.cell) ** 2
        with np.errstate(divide="ignore"):
            return np.sqrt(k * area / (np.pi * count))

    def candidates(self, c: np.ndarray, radius: np.ndarray, k: int):
        """Every particle within ``radius`` of each centre, as original indices padded with
        ``n`` into a (M, K) array (K > k). A centre whose disk holds more than
        ``_MAX_CANDIDATES`` particles gets none (the caller's check then fails)."""
        m = len(c)
        n = len(self.order)
        cell = self.cell
        fx = c[:, 0] - self.lo[0]
        fy = c[:, 1] - self.lo[1]
        r0 = np.maximum(np.floor((fy - radius) / cell), 0).astype(np.int64)
        r1 = np.minimum(np.floor((fy + radius) / cell), self.ncy - 1).astype(np.int64)
        nr = int(max((r1 - r0).max(initial=-1) + 1, 1))
        rows = r0[:, None] + np.arange(nr)
        ok = rows <= r1[:, None]
        ylo = rows * cell
        gap = np.maximum(np.maximum(ylo - fy[:, None], fy[:, None] - (ylo + cell)), 0.0)
        w = np.sqrt(np.maximum(radius[:, None] ** 2 - gap**2, 0.0))
        c0 = np.floor((fx[:, None] - w) / cell)
        c1 = np.floor((fx[:, None] + w) / cell)
        ok &= (gap <= radius[:, None]) & (c1 >= 0) & (c0 <= self.ncx - 1)
        c0 = np.clip(c0, 0, self.ncx - 1).astype(np.int64)
        c1 = np.clip(c1, 0, self.ncx - 1).astype(np.int64)
        base = np.minimum(rows, self.ncy - 1) * self.ncx
        first = self.start[base + c0]
        length = np.where(ok, self.start[base + c1 + 1] - first, 0)
        total = length.sum(axis=1)
        big = total > _MAX_CANDIDATES
        if np.any(big):
            length[big] = 0
            total[big] = 0
        width = max(int(total.max(initial=0)), k) + 1
        cand = np.full((m, width), n, dtype=np.int64)
        lf = length.ravel()
        excl = np.cumsum(lf) - lf
        src = np.repeat(first.ravel() - excl, lf)
        src += np.arange(len(src))
        cand[np.arange(width) < total[:, None]] = self.order[src]
        return cand


class LeastSquaresInterpolator:
    """Least-squares polynomial of total degree ``degree`` through the ``k`` nearest
    particles, evaluated at the query point.

    For query q with neighbours p_m, z_m = (p_m − q)/s (s = distance of the k-th
    neighbour) and Vandermonde V_ma = z_m^a (k × nm, the monomials ordered x, y, x², xy,
    y², …, by degree, with the constant *last*); the value at q is e_cᵀ (VᵀV)⁻¹ Vᵀ u
    (e_c picks the constant), so the coefficients are c = V (VᵀV)⁻¹ e_c. Two recipes:

    ``cholesky`` (default for degree ≤ 4)
        VᵀV from the moments Σ_m z_m^(a+b), its Cholesky factor L, then (VᵀV) y = e_c by
        two triangular solves (the first is one division: e_c is last) and c = V y.
    ``qr`` (default for degree ≥ 5)
        Householder QR of V (LAPACK geqrf; Q k × nm as its nm reflectors, R nm × nm); with
        V = QR, c = Q R⁻ᵀ e_c, and as e_c is the last unit vector, R⁻ᵀ e_c = e_c / R_cc, so
        c = Q e_c / R_cc (Q e_c by applying the reflectors to e_c). The error is O(κ(V) ε)
        instead of O(κ(V)² ε).

    The k nearest (ties at equal squared distance broken by global id) are found among
    candidates: all particles within a radius R of a *centre* (the query itself, or with
    :meth:`around` the particle whose quadrature points the queries are), gathered from a
    cell index. The k smallest of the candidates are the k nearest of all particles when
    the ball of radius d_k around q lies in the disk of radius R (d_k + |q − centre| ≤ R);
    a query for which that fails is searched again with the KD-tree, so the answer never
    depends on which particles beyond d_k are present. ``reach`` is d_k: every particle
    within d_k of q (ties included) decides the answer, and nothing else does.

    Widening (degree ≥ 5 by default, ``widen``): k points that lie on ``degree`` lines do not
    determine a polynomial of that degree (a quintic on 5 grid rows), which happens next to
    a straight boundary on a grid, where the k nearest of a quadrature point fill a half
    disk. Such a query is fitted again to its ⌈1.5 k'⌉ nearest (k' = k, then the last
    count) until the fit is determined; its reach is then the distance of the last
    neighbour used. The decision depends only on the k' nearest, so the answer is still
    independent of the particles beyond the reach. The result is padded to the widest fit
    (index of the nearest neighbour, coefficient 0).
    """

    name = "lsq"
    search_seconds = 0.0

    def __init__(self, points: np.ndarray, ids: np.ndarray, degree: int = 3, k: int = 20,
                 workers: int = 1, fit: str | None = None, widen: bool | None = None):
        if isinstance(degree, bool) or degree not in DEGREES:
            raise ValueError(f"lsq degree must be one of {list(DEGREES)}, got {degree!r}")
        if fit is None:
            fit = "qr" if degree >= _QR_FROM else "cholesky"
        if fit not in FITS:
            raise ValueError(f"lsq fit must be one of {list(FITS)}, got {fit!r}")
        self.fit = fit
        self.widen = degree >= _QR_FROM if widen is None else bool(widen)
        nm = n_monomials(degree)
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < nm:
            raise ValueError(
                f"lsq neighbours must be an integer ≥ {nm} (the number of monomials of degree "
                f"{degree}); got {k!r}. Typical: 12 for degree 2, 20 for degree 3, "
                "30 for degree 5, 50 for degree 7"
            )
        if len(points) < k:
            raise ValueError(f"lsq interpolation needs at least {k} particles, got {len(points)}")
        t0 = time.perf_counter()
        self.points = points = np.ascontiguousarray(points, dtype=float)
        self.ids = ids = np.asarray(ids)
        self.degree, self.k, self.workers = degree, int(k), workers
        self._tree = None
        self._work = None
        self._bufs = {}
        self.cells = _CellIndex(points, k=self.k)
        # coordinates and ids, padded with one far-away "particle" (index n)
        self._x = np.append(points[:, 0], _FAR)
        self._y = np.append(points[:, 1], _FAR)
        self._ids = np.append(ids.astype(np.int64), np.iinfo(np.int64).max)
        exps = _monomial_exponents(degree)
        self._exps = exps
        # the Gram matrix in the basis order (x, y, x², …, 1): the constant last, so that
        # (VᵀV)⁻¹ e₀ is one back substitution after the Cholesky factorisation
        basis = np.r_[1:nm, 0]
        sums = exps[basis][:, None, :] + exps[basis][None, :, :]
        self._gidx = np.array([[_monomial_index(a, b) for a, b in row] for row in sums])
        self._basis = exps[basis]  # the Vandermonde's columns (QR fit): constant last
        self.search_seconds += time.perf_counter() - t0

    @property
    def tree(self) -> cKDTree:
        """The KD-tree of the source particles (built on first use: the fallback search)."""
        if self._tree is None:
            self._tree = cKDTree(self.points)
        return self._tree

    def __call__(self, q: np.ndarray) -> Interpolation:
        q = np.asarray(q, dtype=float).reshape(-1, 2)
        return self.around(q, q[:, None, :])

    def around(self, centres: np.ndarray, q: np.ndarray, valid: np.ndarray | None = None
               ) -> Interpolation:
        """The interpolation at query points grouped around centres.

        ``q`` (M, P, 2) holds P query points near each of the M ``centres`` (M, 2) (the
        grouping only speeds the search: all queries of a centre share one candidate
        disk); ``valid`` (M, P) selects the queries wanted (all if omitted). Returns the
        interpolation of ``q[valid]``, in that (row-major) order.
        """
        centres, q, valid = grouped_queries(centres, q, valid)
        counts = valid.sum(axis=1)
        nq = int(counts.sum())
        k = self.k
        indices = np.empty((nq, k), dtype=np.int64)
        coefs = np.empty((nq, k))
        reach = np.empty(nq)
        offsets = np.concatenate([[0], np.cumsum(counts)])
        wide = []
        for lo in range(0, len(centres), _CENTRES):
            hi = min(len(centres), lo + _CENTRES)
            a, b = offsets[lo], offsets[hi]
            if a == b:
                continue
            bad = self._batch(centres[lo:hi], q[lo:hi], valid[lo:hi], indices[a:b],
                              coefs[a:b], reach[a:b])
            if len(bad):
                qb = q[lo:hi][valid[lo:hi]][bad]
                wide.append((a + bad, *self._widened(qb)))
        if wide:  # pad every fit to the widest (nearest neighbour, coefficient 0)
            width = max(w[1].shape[1] for w in wide)
            indices = np.concatenate(
                [indices, np.repeat(indices[:, :1], width - k, axis=1)], axis=1)
            coefs = np.concatenate([coefs, np.zeros((nq, width - k))], axis=1)
            for pos, idx, coef, rch in wide:
                kw = idx.shape[1]
                indices[pos, :kw] = idx
                indices[pos, kw:] = idx[:, :1]
                coefs[pos, :kw] = coef
                coefs[pos, kw:] = 0.0
                reach[pos] = rch
        return Interpolation(indices, coefs, reach)

    def _widened(self, q: np.ndarray):
        """Fits of the queries ``q`` whose k nearest did not determine the polynomial, to
        ever more neighbours (class docstring). Returns (indices, coefficients, reach)."""
        n = len(self.points)
        k = self.k
        out = None
        todo = np.arange(len(q))
        while len(todo):
            k = min(n, -(-3 * k // 2))
            idx, d2 = self._exact_neighbours(q[todo], k)
            dk = np.sqrt(d2)
            zx = (self.points[idx, 0] - q[todo, 0, None]) / dk[:, None]
            zy = (self.points[idx, 1] - q[todo, 1, None]) / dk[:, None]
            coef = np.empty_like(zx)
            bad = self._fit_qr(zx, zy, coef)
            if out is None:
                out = (np.empty((len(q), k), dtype=np.int64), np.zeros((len(q), k)),
                       np.empty(len(q)))
            else:  # later rounds are wider: grow the result, padded
                grow = k - out[0].shape[1]
                out = (np.concatenate([out[0], np.repeat(out[0][:, :1], grow, 1)], axis=1),
                       np.concatenate([out[1], np.zeros((len(q), grow))], axis=1), out[2])
            done = todo[~bad]
            out[0][done] = idx[~bad]
            out[1][done] = coef[~bad]
            out[2][done] = dk[~bad]
            if np.any(bad) and k == n:
                self._raise(q[todo[bad][0]])
            todo = todo[bad]
        return out

    # ---------------------------------------------------------------------------- search

    def _batch(self, c, q, valid, out_idx, out_coef, out_reach) -> np.ndarray:
        """Neighbours and fits of one batch of centres, written into the out arrays.

        Returns the positions (in the batch's valid queries) of the fits that were not
        determined (only with widening; otherwise they raise)."""
        t0 = time.perf_counter()
        k = self.k
        m, p = valid.shape
        off = q - c[:, None, :]
        rq = np.hypot(off[..., 0], off[..., 1])  # (m, p) distance of each query to its centre
        radius = np.where(valid, rq, 0.0).max(axis=1) + _BETA * self.cells.kth_distance(c, k)
        radius = np.where(np.isfinite(radius), radius, 0.0)
        cand = self.cells.candidates(c, radius, k)
        width = cand.shape[1]
        # squared distances of all m·p queries to their centre's candidates, computed as
        # (p − q)·(p − q) like every rank does; invalid queries are dropped afterwards
        dx = self._scratch("dx", (m, p, width))
        dy = self._scratch("dy", (m, p, width))
        np.subtract(self._x[cand][:, None, :], q[..., 0, None], out=dx)
        np.subtract(self._y[cand][:, None, :], q[..., 1, None], out=dy)
        dx = dx.reshape(m * p, width)
        dy = dy.reshape(m * p, width)
        d2 = np.multiply(dx, dx, out=self._scratch("d2", (m * p, width)))
        key = self._scratch("key", (m * p, width), np.int64)
        d2 += np.multiply(dy, dy, out=key.view(np.float64))
        # sort keys: d² with its low mantissa bits replaced by the candidate's slot, so a
        # plain (fast) sort gives the order and the slots; keys equal when truncated at the
        # k-th place are settled exactly below
        bits = max(1, int(width - 1).bit_length())
        mask = np.int64((1 << bits) - 1)
        np.bitwise_and(d2.view(np.int64), ~mask, out=key)
        key |= np.arange(width, dtype=np.int64)
        key.view(np.float64).sort(axis=1)
        if valid.all():
            rows = np.arange(m * p)
            key = key[:, : k + 1]
        else:
            rows = np.flatnonzero(valid.ravel())
            key = key[rows, : k + 1]
        centre = rows // p
        rq = rq.ravel()[rows]
        slots = key[:, :k] & mask
        tie = (key[:, k - 1] >> bits) == (key[:, k] >> bits)
        if np.any(tie):
            t = np.flatnonzero(tie)
            ids = self._ids[cand[centre[t]]]
            slots[t] = np.lexsort((ids, d2[rows[t]]), axis=-1)[:, :k]
        flat = slots + (rows * width)[:, None]
        d2k = d2.ravel()[flat[:, k - 1]]
        # s² = the largest d² of the k: keys equal when truncated may hold it out of place
        near = (key[:, k - 2] >> bits) == (key[:, k - 1] >> bits) if k > 1 else tie
        near &= ~tie
        if np.any(near):
            t = np.flatnonzero(near)
            d2k[t] = d2.ravel()[flat[t]].max(axis=1)
        dk = np.sqrt(d2k)
        rc = radius[centre]
        good = dk + rq <= rc - (1e-9 * rc + self.cells.slack)
        px = dx.ravel()[flat]
        py = dy.ravel()[flat]
        idx = cand.ravel()[slots + (centre * width)[:, None]]
        self.search_seconds += time.perf_counter() - t0
        if not good.all():
            bad = np.flatnonzero(~good)
            qb = q.reshape(-1, 2)[rows[bad]]
            bidx, bd2 = self._exact_neighbours(qb)
            idx[bad] = bidx
            px[bad] = self.points[bidx, 0] - qb[:, 0, None]
            py[bad] = self.points[bidx, 1] - qb[:, 1, None]
            dk[bad] = np.sqrt(bd2)
        out_idx[:] = idx
        out_reach[:] = dk
        px /= dk[:, None]
        py /= dk[:, None]
        qv = q.reshape(-1, 2)
        nq = len(rows)
        bad = []
        for lo in range(0, nq, _FIT_CHUNK):
            hi = min(nq, lo + _FIT_CHUNK)
            b = self._fit(px[lo:hi], py[lo:hi], out_coef[lo:hi])
            if np.any(b):
                if not self.widen:
                    self._raise(qv[rows[lo:hi][b][0]])
                bad.append(lo + np.flatnonzero(b))
        return np.concatenate(bad) if bad else np.empty(0, dtype=np.int64)

    def _exact_neighbours(self, q: np.ndarray, k: int | None = None):
        """The k nearest particles of each query (ties broken by id) with the KD-tree,
        widening the query until no particle beyond the returned ones can tie.

        Returns the indices (Q, k) and the squared distance of the k-th (Q,).
        """
        t0 = time.perf_counter()
        k = self.k if k is None else k
        n = len(self.points)
        out = np.empty((len(q), k), dtype=np.int64)
        out_d2 = np.empty(len(q))
        todo = np.arange(len(q))
        kk = min(k + _EXTRA, n)
        while len(todo):
            dist, idx = self.tree.query(q[todo], k=kk, workers=self.workers)
            if kk == 1:
                dist, idx = dist[:, None], idx[:, None]
            d2 = np.sum((self.points[idx] - q[todo, None, :]) ** 2, axis=2)
            order = np.lexsort((self.ids[idx], d2), axis=-1)[:, :k]
            idx = np.take_along_axis(idx, order, axis=1)
            d2k = np.take_along_axis(d2, order[:, -1:], axis=1)[:, 0]
            done = (kk >= n) | (np.sqrt(d2k) < dist[:, -1] * (1.0 - 1e-12))
            out[todo[done]] = idx[done]
            out_d2[todo[done]] = d2k[done]
            todo = todo[~done]
            kk = min(2 * kk, n)
        self.search_seconds += time.perf_counter() - t0
        return out, out_d2

    # ---------------------------------------------------------------------------- fit

    def _scratch(self, name: str, shape: tuple, dtype=np.float64) -> np.ndarray:
        """A scratch array kept between batches (fresh memory costs page faults)."""
        size = int(np.prod(shape))
        buf = self._bufs.get(name)
        if buf is None or buf.size < size or buf.dtype != dtype:
            buf = np.empty(size, dtype=dtype)
            self._bufs[name] = buf
        return buf[:size].reshape(shape)

    def _workspace(self, nq: int):
        """Scratch arrays of the fit for nq queries (kept: no page faults per batch)."""
        n2, nm, k = n_monomials(2 * self.degree), n_monomials(self.degree), self.k
        if self._work is None or self._work[0] < nq:
            size = nq
            self._work = (size, np.empty(n2 * size * k), np.empty(n2 * size),
                          np.empty(nm * nm * size))
        _, mon, mom, chol = self._work
        return (mon[: n2 * nq * k].reshape(n2, nq, k), mom[: n2 * nq].reshape(n2, nq),
                chol[: nm * nm * nq].reshape(nm, nm, nq))

    def _fit(self, zx: np.ndarray, zy: np.ndarray, out: np.ndarray) -> np.ndarray:
        """Coefficients (Q, k) of the fits with scaled offsets z = (p − q)/s (Q, k), into
        ``out``. Returns a mask (Q,) of the fits that are not determined."""
        if self.fit == "qr":
            return self._fit_qr(zx, zy, out)
        return self._fit_cholesky(zx, zy, out)

    def _fit_qr(self, zx: np.ndarray, zy: np.ndarray, out: np.ndarray) -> np.ndarray:
        """The QR recipe (class docstring): c = Q e_c / R_cc of V = QR, V (Q, k, nm)."""
        nq, k = zx.shape
        deg = self.degree
        px = [np.ones_like(zx), zx]
        py = [np.ones_like(zy), zy]
        for _ in range(2, deg + 1):
            px.append(px[-1] * zx)
            py.append(py[-1] * zy)
        vand = np.empty((nq, k, len(self._basis)))
        for col, (a, b) in enumerate(self._basis):
            np.multiply(px[a], py[b], out=vand[:, :, col])
        nm = vand.shape[2]
        with np.errstate(invalid="ignore", divide="ignore"):
            # Householder QR (LAPACK geqrf, as "raw": the reflectors v_i, τ_i and R in h,
            # transposed); Q e_c = H_0 … H_(nm−1) e_c applied here, O(k) per reflector,
            # instead of forming Q (orgqr), which costs as much again as the factorisation
            h, tau = np.linalg.qr(vand, mode="raw")
            x = out
            x[:] = 0.0
            x[:, nm - 1] = 1.0
            for i in range(nm - 1, -1, -1):
                v = h[:, i, i:]  # v_i below the diagonal; its leading 1 is implicit
                xi = x[:, i:]
                s = (xi[:, 0] + np.einsum("qk,qk->q", v[:, 1:], xi[:, 1:])) * tau[:, i]
                xi[:, 0] -= s
                xi[:, 1:] -= s[:, None] * v[:, 1:]
            x /= h[:, nm - 1, nm - 1][:, None]  # R_cc
        # |Q| ≤ 1, so Σ_m |c_m| ≤ √k / |R_cc|: a tiny R_cc is a V without full rank
        bad = ~np.isfinite(out).all(axis=1) | (np.abs(out).sum(axis=1) > _LIMIT)
        # ... but a rank-deficient V need not give a large Σ|c|: what fails then is
        # exactness, Vᵀc = e_c (the compiled kernel's test, sphpetsc.fit.compiled._EXACTNESS)
        moments = np.einsum("qk,qka->qa", out, vand)
        moments[:, nm - 1] -= 1.0
        # and a rank-deficient V has no unique c (two correct solvers differ by O(1))
        with np.errstate(invalid="ignore", divide="ignore"):
            rank = (np.abs(np.diagonal(h, axis1=1, axis2=2))
                    / np.linalg.norm(vand, axis=1)).min(axis=1)
            return bad | ~(np.abs(moments).max(axis=1) <= _EXACTNESS) | ~(rank > _RANK)

    def _raise(self, b: np.ndarray) -> None:
        """One clear error for a query point ``b`` whose fit is not determined."""
        raise ValueError(
            f"lsq interpolation: the {self.k} particles nearest to ({b[0]:.6g}, {b[1]:.6g}) "
            f"do not determine a degree-{self.degree} polynomial (nearly collinear); "
            "use more neighbours or a lower degree"
        )

    def _fit_cholesky(self, zx: np.ndarray, zy: np.ndarray, out: np.ndarray) -> np.ndarray:
        """The normal-equations recipe (class docstring), vectorised over the queries."""
        nq, k = zx.shape
        deg = self.degree
        nm = n_monomials(deg)
        mon, mom, chol = self._workspace(nq)
        # monomials of degree 1 … 2·degree of every neighbour, by degree (x^d, …, y^d), and
        # their sums, the moments Σ_m z_m^α (one matrix-vector product)
        mon[1] = zx
        mon[2] = zy
        start = 1
        for d in range(2, 2 * deg + 1):
            prev, start = start, start + d
            np.multiply(mon[prev:prev + d], zx, out=mon[start:start + d])
            np.multiply(mon[prev + d - 1], zy, out=mon[start + d])
        mom[0] = k
        np.dot(mon[1:].reshape(-1, k), np.ones(k), out=mom[1:].reshape(-1))
        # Cholesky factor L (lower) of the Gram matrix G_ab = mom[gidx[a, b]] (constant
        # monomial last), vectorised over the queries; only the lower triangle is used
        gidx = self._gidx
        with np.errstate(invalid="ignore", divide="ignore"):
            for j in range(nm):
                lj = chol[j, :j]
                piv = chol[j, j]
                np.subtract(mom[gidx[j, j]], np.einsum("pq,pq->q", lj, lj), out=piv)
                np.sqrt(piv, out=piv)
                if j + 1 < nm:
                    below = chol[j + 1:, j]
                    np.take(mom, gidx[j + 1:, j], axis=0, out=below)
                    if j:
                        below -= np.einsum("ipq,pq->iq", chol[j + 1:, :j], lj)
                    below /= piv
            # (VᵀV) y = e_last: L w = e_last gives w = e_last / L_ll, then Lᵀ y = w
            y = np.empty((nm, nq))
            y[nm - 1] = 1.0 / chol[nm - 1, nm - 1] ** 2
            for i in range(nm - 2, -1, -1):
                y[i] = -np.einsum("pq,pq->q", chol[i + 1:, i], y[i + 1:]) / chol[i, i]
        c = np.einsum("aqk,aq->qk", mon[1:nm], y[: nm - 1], out=out)
        c += y[nm - 1][:, None]
        # c is finite where y is (|z| ≤ 1 bounds every monomial by 1, so Σ_m |c_m| ≤
        # k·Σ_a |y_a|): Σ_m |c_m| is summed only where that bound exceeds the limit
        bad = ~np.isfinite(y).all(axis=0)
        big = np.flatnonzero(k * np.abs(y).sum(axis=0) > _LIMIT)
        if len(big):
            bad[big] |= np.abs(c[big]).sum(axis=1) > _LIMIT
        # exactness Vᵀc = e_c (a rank-deficient V; see _fit_qr)
        err = np.abs(c.sum(axis=1) - 1.0)
        for a in range(1, nm):
            np.maximum(err, np.abs(np.einsum("qk,qk->q", c, mon[a])), out=err)
        with np.errstate(invalid="ignore"):
            return bad | ~(err <= _EXACTNESS)


def _not_determined(name: str, k: int, degree: int, b: np.ndarray) -> ValueError:
    """The one-line error of a fit whose neighbours do not determine its polynomial."""
    return ValueError(
        f"{name} interpolation: the {k} particles nearest to ({b[0]:.6g}, {b[1]:.6g}) do "
        f"not determine a degree-{degree} polynomial (nearly collinear); use more "
        "neighbours or a lower degree"
    )


def _pad(idx: np.ndarray, coef: np.ndarray, width: int):
    """(indices, coefficients) padded to ``width`` columns with the nearest neighbour's
    index and coefficient 0."""
    grow = width - idx.shape[1]
    if grow <= 0:
        return idx, coef
    return (np.concatenate([idx, np.repeat(idx[:, :1], grow, axis=1)], axis=1),
            np.concatenate([coef, np.zeros((len(coef), grow))], axis=1))


def _widen_rows(idx, coef, reach, pos, w_idx, w_coef, w_reach):
    """Rows ``pos`` of a result replaced by wider fits, everything padded to the widest."""
    width = max(idx.shape[1], w_idx.shape[1])
    idx, coef = _pad(idx, coef, width)
    w_idx, w_coef = _pad(w_idx, w_coef, width)
    idx[pos] = w_idx
    coef[pos] = w_coef
    reach[pos] = w_reach
    return idx, coef, reach


def _per_particle_widened(fit, centres, q, valid, k, n, widen, name, degree) -> Interpolation:
    """One fit per centre (``fit(k, centres, q, valid)`` → indices, coefficients, reach,
    bad per centre: 0 fine, 1 not determined, 2 not covering its queries, 3 a Lebesgue
    constant above the bound), each bad centre refitted to its ⌈1.5 k'⌉ nearest until it
    is fine (``widen``; else ``ValueError``); a fit bad only by its Lebesgue constant is
    kept after :data:`LEBESGUE_ROUNDS` refits or when no wider fit is possible."""
    idx, coef, reach, bad = fit(k, centres, q, valid)
    counts = valid.sum(axis=1)
    first = np.concatenate([[0], np.cumsum(counts)])
    rounds = 0
    while bad.any():
        if rounds >= LEBESGUE_ROUNDS or k == n or not widen:
            bad[bad == 3] = 0  # well determined, only not as stable as wished: kept
            if not bad.any():
                break
        rounds += 1
        which = np.flatnonzero(bad)
        if not widen or k == n:
            b = centres[which[0]]
            if bad[which[0]] == 1:
                raise _not_determined(name, k, degree, b)
            raise ValueError(f"{name} interpolation: the {k} particles nearest to "
                             f"({b[0]:.6g}, {b[1]:.6g}) do not reach its farthest quadrature "
                             "point; use more neighbours")
        k = min(n, -(-3 * k // 2))
        w_idx, w_coef, w_reach, w_bad = fit(k, centres[which], q[which], valid[which])
        ok = (w_bad == 0) | (w_bad == 3)  # a wider fit replaces a poorly conditioned one
        rows = (np.concatenate([np.arange(first[c], first[c + 1]) for c in which[ok]])
                if ok.any() else np.empty(0, dtype=np.int64))
        sub = np.repeat(ok, counts[which])
        idx, coef, reach = _widen_rows(idx, coef, reach, rows, w_idx[sub], w_coef[sub],
                                       w_reach[sub])
        bad = np.zeros_like(bad)
        bad[which] = w_bad
    return Interpolation(idx, coef, reach)


def _per_particle(fit, points, centres, q, valid, k, widen, name, degree,
                  anchor: bool) -> Interpolation:
    """The rules ``lsqp``/``lsqpa`` (:class:`PerParticleLeastSquares`) from a per-centre
    ``fit`` (see :func:`_per_particle_widened`): the fit P_i evaluated at every query;
    with ``anchor``, where the centre is a particle m, the value at q is taken as
    u_m + P_i(q) − P_i(x_i) (exact for the same polynomials)."""
    if not anchor:
        return _per_particle_widened(fit, centres, q, valid, k, len(points), widen, name,
                                     degree)
    active = valid.any(axis=1)
    q2 = np.concatenate([q, centres[:, None, :]], axis=1)
    v2 = np.concatenate([valid, active[:, None]], axis=1)
    res = _per_particle_widened(fit, centres, q2, v2, k, len(points), widen, name, degree)
    counts = v2.sum(axis=1)
    last = np.cumsum(counts) - 1  # each centre's own row (its query list ends with it)
    grp = np.repeat(np.arange(len(centres)), counts)
    own = last[grp]
    me = res.indices[own, 0]  # the nearest: the centre's own particle, if it is one
    hit = np.all(points[me] == centres[grp], axis=1)
    coef = res.coefficients - np.where(hit[:, None], res.coefficients[own], 0.0)
    keep = np.ones(len(grp), dtype=bool)
    keep[last[active]] = False
    return Interpolation(np.column_stack([res.indices, me])[keep],
                         np.column_stack([coef, hit.astype(float)])[keep], res.reach[keep])


class PerParticleLeastSquares(LeastSquaresInterpolator):
    """The rule ``lsqp``: one least-squares fit per particle, evaluated at all its nodes.

    With :meth:`around`, the polynomial P_i of total degree ``degree`` is fitted once
    around each *centre* x_i to its k nearest particles (ties by id), by Householder QR of
    the Vandermonde V on z = (p − x_i)/d_k (V = QR); the coefficients of its value at a
    query q are c(q) = V (VᵀV)⁻¹ φ(z_q) = Q R⁻ᵀ φ(z_q) (rule ``lsqp``). With ``anchor``
    (rule ``lsqpa``), where the centre is a particle m (the stencil's case), the value at
    q is u_m + P_i(q) − P_i(x_i), coefficients c(q) − c(x_i) + e_m, so that the stencil's
    row Σ_j w_j (u(x_ij) − u_i) is Σ_j w_j (P_i(x_ij) − P_i(x_i)) = ΔP_i(x_i) for a rule
    exact for w·P_i, whatever the kernel (a GMLS Laplacian); ``lsqp``'s row is that plus
    (P_i(x_i) − u_i) Σ_j w_j (docs/kernels.md). Both are exact for the polynomials of the
    degree, as ``lsq`` is. This
    costs one fit per particle instead of one per quadrature node; the per-node rule
    ``lsq`` is the paper's reading. The reach of a query is d_k + |q − x_i|: the answer
    depends on the particles within d_k of x_i, which lie within that radius of q.

    A centre is refitted to its ⌈1.5 k'⌉ nearest (``widen``, default on) while V is rank
    deficient (min_j |R_jj|/‖V_j‖ ≤ 1e-10), Σ|c| > 1e6 at a query, or d_k is below the
    distance of its farthest query (the fit's disk must cover every node). Called on
    query points alone (``__call__``), each query is its own centre (the ``lsq`` fit,
    by QR).
    """

    name = "lsqp"
    #: every node of a row gets the same neighbour list (the stencil merges them)
    shared_rows = True

    def __init__(self, points: np.ndarray, ids: np.ndarray, degree: int = 3, k: int = 20,
                 workers: int = 1, widen: bool | None = True, anchor: bool = False,
                 lebesgue: float = np.inf):
        super().__init__(points, ids, degree, k, workers, fit="qr",
                         widen=True if widen is None else widen)
        self.lebesgue = float(lebesgue)
        self.anchor = bool(anchor)
        self.name = "lsqpa" if anchor else "lsqp"

    def around(self, centres: np.ndarray, q: np.ndarray, valid: np.ndarray | None = None
               ) -> Interpolation:
        """The interpolation of ``q[valid]`` (row-major), one fit per row of ``centres``."""
        centres, q, valid = grouped_queries(centres, q, valid)
        return _per_particle(self._fit_centres, self.points, centres, q, valid, self.k,
                             self.widen, self.name, self.degree, self.anchor)

    def _fit_centres(self, k: int, centres: np.ndarray, q: np.ndarray, valid: np.ndarray):
        """One QR fit per centre to its k nearest (see the class docstring)."""
        nq = int(valid.sum())
        out_idx = np.empty((nq, k), dtype=np.int64)
        out_coef = np.zeros((nq, k))
        out_reach = np.empty(nq)
        bad = np.zeros(len(centres), dtype=np.int8)
        counts = valid.sum(axis=1)
        first = np.concatenate([[0], np.cumsum(counts)])
        ex = self._exps  # standard order, the constant first
        for lo in range(0, len(centres), _FIT_CHUNK):
            hi = min(len(centres), lo + _FIT_CHUNK)
            sel = lo + np.flatnonzero(counts[lo:hi])
            if not len(sel):
                continue
            c = centres[sel]
            idx, d2k = self._exact_neighbours(c, k)
            dk = np.sqrt(d2k)
            z = (self.points[idx] - c[:, None, :]) / dk[:, None, None]
            vand = z[..., 0, None] ** ex[:, 0] * z[..., 1, None] ** ex[:, 1]  # (m, k, nm)
            qq, rr = np.linalg.qr(vand)
            diag = np.abs(np.diagonal(rr, axis1=1, axis2=2))
            with np.errstate(invalid="ignore", divide="ignore"):
                worst = (diag / np.linalg.norm(vand, axis=1)).min(axis=1)
            off = q[sel] - c[:, None, :]
            dist = np.hypot(off[..., 0], off[..., 1])
            v = valid[sel]
            rmax = np.where(v, dist, 0.0).max(axis=1)
            sing = ~(worst > _RANK)
            rr[sing] = np.eye(rr.shape[1])  # placeholder: these centres are refitted
            e = off / dk[:, None, None]
            phi = e[..., 0, None] ** ex[:, 0] * e[..., 1, None] ** ex[:, 1]  # (m, P, nm)
            w = np.linalg.solve(np.transpose(rr, (0, 2, 1)), np.transpose(phi, (0, 2, 1)))
            coef = np.transpose(qq @ w, (0, 2, 1))  # (m, P, k)
            rows = np.concatenate([np.arange(first[i], first[i + 1]) for i in sel])
            out_idx[rows] = np.repeat(idx, counts[sel], axis=0)
            out_reach[rows] = (dk[:, None] + dist)[v]
            cv = coef[v]
            # the fit's Lebesgue constant at its queries (NaN stays NaN: not determined)
            leb = np.zeros(len(sel))
            np.maximum.at(leb, np.repeat(np.arange(len(sel)), counts[sel]),
                          np.abs(cv).sum(axis=1))
            big = ~(leb <= _LIMIT)
            cv[np.repeat(sing | big, counts[sel])] = 0.0
            out_coef[rows] = cv
            bad[sel] = np.where(sing | big, 1, np.where(dk < rmax, 2,
                                                        np.where(leb > self.lebesgue, 3, 0)))
        return out_idx, out_coef, out_reach, bad


def _backend(backend: str | None) -> str:
    """``numba`` or ``numpy``: the implementation of the least-squares rules to use."""
    import os

    choice = os.environ.get("SPHPETSC_KERNEL", "auto") if backend is None else backend
    if choice not in BACKENDS:
        src = "backend" if backend is not None else "SPHPETSC_KERNEL"
        raise ValueError(f"{src} must be one of {list(BACKENDS)}, got {choice!r}")
    if choice == "numpy":
        return "numpy"
    try:
        from sphpetsc.fit import compiled  # noqa: F401
    except (ImportError, RuntimeError, OSError) as err:  # no numba, or it cannot cache
        if choice == "numba":
            raise ValueError("the numba kernel was asked for (backend or SPHPETSC_KERNEL "
                             f"'numba') but sphpetsc.fit.compiled does not import ({err}); "
                             "install numba or use 'numpy'") from None
        return "numpy"
    return "numba"


def make_interpolator(name: str, points: np.ndarray, ids: np.ndarray, spacing: float,
                      degree: int = 3, neighbours: int = 20, workers: int = 1,
                      bounds: tuple[float, float, float, float] | None = None,
                      fit: str | None = None, backend: str | None = None,
                      lebesgue: float = np.inf):
    """The interpolator called ``name`` over source particles ``points`` with global ``ids``.

    ``bounds``, a box containing every particle (the domain's), tightens the reported reach
    of ``delaunay``. ``fit`` (``lsq`` only; one of :data:`FITS`) overrides the default
    recipe of the degree (Cholesky below degree 5, QR from it); an override that is not the
    default is served by the numpy path. ``backend`` (one of :data:`BACKENDS`; default the
    environment variable ``SPHPETSC_KERNEL``, else ``auto``) picks the implementation of
    the least-squares rules: the compiled kernel (numba, one thread; ``workers`` is then
    unused) or the numpy reference. Both give the same rows to rounding. ``lebesgue``
    (``lsqp``/``lsqpa``): the bound on a fit's Lebesgue constant above which a centre is
    refitted to more neighbours (:data:`LEBESGUE_ROUNDS`; default none).
    """
    if name == "nearest3":
        return Nearest3Interpolator(points, ids, workers)
    if name == "delaunay":
        return DelaunayInterpolator(points, ids, spacing, workers, bounds)
    if name in LEAST_SQUARES:
        use = _backend(backend)
        default_fit = "qr" if degree >= _QR_FROM else "cholesky"
        if name == "lsq" and fit is not None and fit != default_fit:
            use = "numpy"
        if name != "lsq" and fit not in (None, "qr"):
            raise ValueError(f"{name} fits by QR only, got fit={fit!r}")
        anchor = {"anchor": True} if name == "lsqpa" else {}
        if name != "lsq":
            anchor["lebesgue"] = lebesgue
        if use == "numba" and isinstance(degree, (int, np.integer)) and degree in DEGREES:
            from sphpetsc.fit import compiled

            if name == "lsq":
                return compiled.CompiledLeastSquares(points, ids, degree, neighbours)
            return compiled.CompiledPerParticle(points, ids, degree, neighbours, **anchor)
        if name == "lsq":
            return LeastSquaresInterpolator(points, ids, degree, neighbours, workers, fit=fit)
        return PerParticleLeastSquares(points, ids, degree, neighbours, workers, **anchor)
    raise ValueError(f"interpolation must be one of {list(INTERPOLATIONS)}, got {name!r}")
