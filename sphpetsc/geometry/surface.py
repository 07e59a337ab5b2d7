"""Closed triangulated surfaces as 3D domains: STL/OBJ (meshio) and gmsh surface meshes.

:class:`SurfaceMesh` answers the protocol of :mod:`sphpetsc.geometry.solids` (``dim``,
``bounds``, ``volume``, ``surface_area``, ``distance`` (positive inside), ``inside``,
``project``, ``boundary_sample`` / ``boundary_count`` / ``boundary_block``, ``tags``).

Queries (our own numba code; docs/surface_queries.md measures it against libigl, VTK
and trimesh): a bounding-volume hierarchy over the triangles (median splits along the
longest axis, leaves of 4), and for each query the nearest triangle by a
depth-first search that visits the nearer child first and starts from the previous
query's nearest triangle (queries are taken in Morton order, so that bound is tight).
The closest point on a triangle is Ericson's region test (Real-Time Collision Detection
§5.1.5), which also says whether it lies on the face, an edge or a vertex. The sign is
that of (p − q)·n with n the angle-weighted pseudonormal of that feature (Bærentzen &
Aanæs 2005): exact for a closed, consistently oriented surface whatever the query's
position, including the near-degenerate ones right above an edge or a vertex, where a
face normal or a ray test would be ambiguous. So ``inside`` needs no ray test and no tie
rule: it is the sign of the distance, and a point on the surface (distance 0) is not
inside.

Checks at construction (each one ValueError line): fewer than 4 triangles, degenerate
(zero-area) triangles, an open surface (an edge not shared by exactly two triangles),
inconsistent orientation (an edge traversed twice the same way), a self-intersecting
surface (two triangles that do not share a vertex and cross: every candidate pair of
the BVH by the segment–triangle test), several disconnected shells are allowed. A surface
whose normals all point inward (negative enclosed volume) is *repaired*: the triangles
are flipped and ``repaired`` says so.

Boundary particles: area-weighted random points on the triangles (seeded), thinned in
one pass so that no two are closer than 0.72 × spacing (a grid hash), which leaves about
one point per spacing² of area; each keeps its triangle's normal and tag. Tags: gmsh
physical surface names (``$PhysicalNames`` of dimension 2), else ``boundary``; ``all``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from sphpetsc.geometry.solids import BoundarySample, Solid

__all__ = ["SurfaceMesh", "read_surface", "torus"]

_LEAF = 4
_THIN = 0.72  # the sample's minimum distance / spacing: about one point per spacing²
_OVERSAMPLE = 6.0  # candidates per spacing² of area before the thinning


# ---------------------------------------------------------------------------- numba kernels

# compiled on first call and cached (numba's on-disk cache needs module-level functions)
@njit(cache=True, inline="always")
def closest(px, py, pz, ax, ay, az, bx, by, bz, cx, cy, cz):
    """Closest point of triangle abc to p and its feature: 0, 1, 2 the vertices a, b,
    c; 3, 4, 5 the edges ab, bc, ca; 6 the face (Ericson §5.1.5)."""
    abx, aby, abz = bx - ax, by - ay, bz - az
    acx, acy, acz = cx - ax, cy - ay, cz - az
    apx, apy, apz = px - ax, py - ay, pz - az
    d1 = abx * apx + aby * apy + abz * apz
    d2 = acx * apx + acy * apy + acz * apz
    if d1 <= 0.0 and d2 <= 0.0:
        return ax, ay, az, 0
    bpx, bpy, bpz = px - bx, py - by, pz - bz
    d3 = abx * bpx + aby * bpy + abz * bpz
    d4 = acx * bpx + acy * bpy + acz * bpz
    if d3 >= 0.0 and d4 <= d3:
        return bx, by, bz, 1
    vc = d1 * d4 - d3 * d2
    if vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
        v = d1 / (d1 - d3)
        return ax + v * abx, ay + v * aby, az + v * abz, 3
    cpx, cpy, cpz = px - cx, py - cy, pz - cz
    d5 = abx * cpx + aby * cpy + abz * cpz
    d6 = acx * cpx + acy * cpy + acz * cpz
    if d6 >= 0.0 and d5 <= d6:
        return cx, cy, cz, 2
    vb = d5 * d2 - d1 * d6
    if vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
        w = d2 / (d2 - d6)
        return ax + w * acx, ay + w * acy, az + w * acz, 5
    va = d3 * d6 - d5 * d4
    if va <= 0.0 and (d4 - d3) >= 0.0 and (d5 - d6) >= 0.0:
        w = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        return bx + w * (cx - bx), by + w * (cy - by), bz + w * (cz - bz), 4
    den = 1.0 / (va + vb + vc)
    v = vb * den
    w = vc * den
    return ax + abx * v + acx * w, ay + aby * v + acy * w, az + abz * v + acz * w, 6

@njit(cache=True)
def nearest_kernel(p, order, tri, faces, lo, hi, left, right, start, end, perm, fnorm, enorm,
            vnorm, fedge, dist, q, face, sign):
    """For every query (in ``order``): the distance to the nearest triangle, the
    closest point, the triangle and the sign (+1 inside, −1 outside)."""
    stack = np.empty(512, dtype=np.int64)
    prev = perm[0]
    for t in range(len(order)):
        i = order[t]
        px, py, pz = p[i, 0], p[i, 1], p[i, 2]
        f = prev  # the previous query's nearest triangle: a tight first bound
        bqx, bqy, bqz, bft = closest(px, py, pz, tri[f, 0, 0], tri[f, 0, 1], tri[f, 0, 2],
                                     tri[f, 1, 0], tri[f, 1, 1], tri[f, 1, 2],
                                     tri[f, 2, 0], tri[f, 2, 1], tri[f, 2, 2])
        best = (px - bqx) ** 2 + (py - bqy) ** 2 + (pz - bqz) ** 2
        bf = f
        stack[0] = 0
        top = 1
        while top > 0:
            top -= 1
            k = stack[top]
            dx = max(lo[k, 0] - px, 0.0, px - hi[k, 0])
            dy = max(lo[k, 1] - py, 0.0, py - hi[k, 1])
            dz = max(lo[k, 2] - pz, 0.0, pz - hi[k, 2])
            if dx * dx + dy * dy + dz * dz >= best:
                continue
            if left[k] < 0:
                for s in range(start[k], end[k]):
                    f = perm[s]
                    qx, qy, qz, ft = closest(px, py, pz, tri[f, 0, 0], tri[f, 0, 1],
                                             tri[f, 0, 2], tri[f, 1, 0], tri[f, 1, 1],
                                             tri[f, 1, 2], tri[f, 2, 0], tri[f, 2, 1],
                                             tri[f, 2, 2])
                    d2 = (px - qx) ** 2 + (py - qy) ** 2 + (pz - qz) ** 2
                    if d2 < best:
                        best, bf, bft = d2, f, ft
                        bqx, bqy, bqz = qx, qy, qz
                continue
            lch, rch = left[k], right[k]
            dl = 0.0
            dr = 0.0
            for a in range(3):
                pv = p[i, a]
                el = max(lo[lch, a] - pv, 0.0, pv - hi[lch, a])
                er = max(lo[rch, a] - pv, 0.0, pv - hi[rch, a])
                dl += el * el
                dr += er * er
            # the nearer child on top of the stack: searched first, tightens the bound
            if dl < dr:
                stack[top] = rch
                stack[top + 1] = lch
            else:
                stack[top] = lch
                stack[top + 1] = rch
            top += 2
        prev = bf
        dist[i] = np.sqrt(best)
        q[i, 0] = bqx
        q[i, 1] = bqy
        q[i, 2] = bqz
        face[i] = bf
        if bft == 6:
            nx, ny, nz = fnorm[bf, 0], fnorm[bf, 1], fnorm[bf, 2]
        elif bft >= 3:
            e = fedge[bf, bft - 3]
            nx, ny, nz = enorm[e, 0], enorm[e, 1], enorm[e, 2]
        else:
            v = faces[bf, bft]
            nx, ny, nz = vnorm[v, 0], vnorm[v, 1], vnorm[v, 2]
        sv = (px - bqx) * nx + (py - bqy) * ny + (pz - bqz) * nz
        sign[i] = -1.0 if sv > 0.0 else 1.0

@njit(cache=True)
def seg_tri(p0, p1, a, b, c):
    """Whether the segment p0p1 crosses triangle abc (Möller–Trumbore, both ends
    strictly apart; coplanar touching is not a crossing)."""
    e1 = b - a
    e2 = c - a
    d = p1 - p0
    h = np.cross(d, e2)
    det = np.dot(e1, h)
    scale = np.sqrt(np.dot(e1, e1) * np.dot(e2, e2) * np.dot(d, d))
    if abs(det) <= 1e-12 * scale:
        return False
    inv = 1.0 / det
    s = p0 - a
    u = inv * np.dot(s, h)
    if u <= 1e-12 or u >= 1.0 - 1e-12:
        return False
    qv = np.cross(s, e1)
    v = inv * np.dot(d, qv)
    if v <= 1e-12 or u + v >= 1.0 - 1e-12:
        return False
    t = inv * np.dot(e2, qv)
    return 1e-12 < t < 1.0 - 1e-12

@njit(cache=True)
def crossing_kernel(tri, faces, tlo, thi, lo, hi, left, right, start, end, perm):
    """The first pair of triangles without a shared vertex that cross, or (−1, −1)."""
    stack = np.empty(512, dtype=np.int64)
    for f in range(len(faces)):
        stack[0] = 0
        top = 1
        while top > 0:
            top -= 1
            k = stack[top]
            if (lo[k, 0] > thi[f, 0] or hi[k, 0] < tlo[f, 0] or lo[k, 1] > thi[f, 1]
                    or hi[k, 1] < tlo[f, 1] or lo[k, 2] > thi[f, 2] or hi[k, 2] < tlo[f, 2]):
                continue
            if left[k] >= 0:
                stack[top] = left[k]
                stack[top + 1] = right[k]
                top += 2
                continue
            for s in range(start[k], end[k]):
                g = perm[s]
                if g <= f:
                    continue
                shared = False
                for x in range(3):
                    for y in range(3):
                        if faces[f, x] == faces[g, y]:
                            shared = True
                if shared:
                    continue
                hit = False
                for x in range(3):
                    if seg_tri(tri[f, x], tri[f, (x + 1) % 3], tri[g, 0], tri[g, 1],
                               tri[g, 2]):
                        hit = True
                    if seg_tri(tri[g, x], tri[g, (x + 1) % 3], tri[f, 0], tri[f, 1],
                               tri[f, 2]):
                        hit = True
                if hit:
                    return f, g
    return -1, -1

@njit(cache=True)
def thin_kernel(points, cell, r2, lo, dims):
    """Greedy thinning in the given order: keep a point when no kept point is within
    √r2 (a grid hash of cell size ≥ √r2: the 27 neighbouring cells suffice)."""
    n = len(points)
    ncell = dims[0] * dims[1] * dims[2]
    head = -np.ones(ncell, dtype=np.int64)
    nxt = -np.ones(n, dtype=np.int64)
    keep = np.zeros(n, dtype=np.bool_)
    for i in range(n):
        ix = int((points[i, 0] - lo[0]) / cell)
        iy = int((points[i, 1] - lo[1]) / cell)
        iz = int((points[i, 2] - lo[2]) / cell)
        ok = True
        for a in range(max(ix - 1, 0), min(ix + 2, dims[0])):
            for b in range(max(iy - 1, 0), min(iy + 2, dims[1])):
                for c in range(max(iz - 1, 0), min(iz + 2, dims[2])):
                    j = head[(a * dims[1] + b) * dims[2] + c]
                    while j >= 0 and ok:
                        d = ((points[i, 0] - points[j, 0]) ** 2
                             + (points[i, 1] - points[j, 1]) ** 2
                             + (points[i, 2] - points[j, 2]) ** 2)
                        if d < r2:
                            ok = False
                        j = nxt[j]
        if ok:
            keep[i] = True
            h = (ix * dims[1] + iy) * dims[2] + iz
            nxt[i] = head[h]
            head[h] = i
    return keep


def _kernels() -> dict:
    """The compiled kernels by name."""
    return {"nearest": nearest_kernel, "crossing": crossing_kernel, "thin": thin_kernel}


# ---------------------------------------------------------------------------- the BVH


def _morton(c: np.ndarray, lo: np.ndarray, hi: np.ndarray, bits: int = 21) -> np.ndarray:
    """63-bit Morton keys of points in the box [lo, hi] (21 bits per axis)."""
    span = np.where(hi > lo, hi - lo, 1.0)
    g = np.clip(((c - lo) / span * ((1 << bits) - 1)).astype(np.uint64), 0, (1 << bits) - 1)
    key = np.zeros(len(c), dtype=np.uint64)
    for b in range(bits):
        for a in range(3):
            key |= ((g[:, a] >> np.uint64(b)) & np.uint64(1)) << np.uint64(3 * b + a)
    return key


def _build_bvh(tlo: np.ndarray, thi: np.ndarray, centroid: np.ndarray):
    """A BVH over the triangles: each node's range split at the median centroid along
    its longest axis, down to leaves of :data:`_LEAF`; boxes bottom-up.

    (Morton order with the index ranges halved builds faster but searched 1.7× slower:
    2.27 against 1.31 CPU s for 2·10⁵ queries on a 10⁵-triangle torus.)"""
    m = len(tlo)
    perm = np.arange(m)
    start, end, left, right = [0], [m], [-1], [-1]
    i = 0
    while i < len(start):  # breadth first: children get larger indices than parents
        s, e = start[i], end[i]
        if e - s > _LEAF:
            idx = perm[s:e]
            c = centroid[idx]
            axis = int(np.argmax(c.max(axis=0) - c.min(axis=0)))
            half = (e - s) // 2
            perm[s:e] = idx[np.argpartition(c[:, axis], half)]
            left[i], right[i] = len(start), len(start) + 1
            start += [s, s + half]
            end += [s + half, e]
            left += [-1, -1]
            right += [-1, -1]
        i += 1
    start, end = np.array(start, np.int64), np.array(end, np.int64)
    left, right = np.array(left, np.int64), np.array(right, np.int64)
    lo = np.empty((len(start), 3))
    hi = np.empty((len(start), 3))
    leaf = np.flatnonzero(left < 0)
    # leaves partition perm: their boxes by reduceat in range order, then parents
    order = leaf[np.argsort(start[leaf])]
    lo[order] = np.minimum.reduceat(tlo[perm], start[order], axis=0)
    hi[order] = np.maximum.reduceat(thi[perm], start[order], axis=0)
    for k in np.flatnonzero(left >= 0)[::-1]:
        lo[k] = np.minimum(lo[left[k]], lo[right[k]])
        hi[k] = np.maximum(hi[left[k]], hi[right[k]])
    return perm, lo, hi, left, right, start, end


# ---------------------------------------------------------------------------- the mesh


def _normalised(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=1, keepdims=True)
    return v / np.where(n > 0, n, 1.0)


class SurfaceMesh(Solid):
    """The region enclosed by a closed triangulated surface.

    Parameters
    ----------
    vertices : array_like (nv, 3)
    faces : array_like (nf, 3)
        Triangles as vertex indices, either orientation (a surface whose triangles all
        face inward is flipped: ``repaired``).
    face_tags : array_like of str (nf,), optional
        A tag per triangle (gmsh physical surface names); default ``boundary``.
    check_intersections : bool
        Run the self-intersection test (O(nf log nf); on by default).

    Raises
    ------
    ValueError
        One line for: too few or degenerate triangles, an open surface, inconsistent
        orientation, a self-intersecting surface.
    """

    def __init__(self, vertices, faces, face_tags=None, check_intersections: bool = True,
                 name: str = "surface"):
        v = np.ascontiguousarray(vertices, dtype=float)
        f = np.ascontiguousarray(faces, dtype=np.int64)
        self.name = name
        if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3:
            raise ValueError(f"{name}: a surface needs vertices (n, 3) and triangles (m, 3), "
                             f"got {v.shape} and {f.shape}")
        if not np.all(np.isfinite(v)):
            raise ValueError(f"{name}: vertices with NaN or infinite coordinates")
        if len(f) < 4 or f.min() < 0 or f.max() >= len(v):
            raise ValueError(f"{name}: a closed surface needs at least 4 triangles with "
                             f"valid vertex indices, got {len(f)}")
        # merge coincident vertices (STL stores every triangle's corners separately)
        v, inv = np.unique(v, axis=0, return_inverse=True)
        f = inv.reshape(-1)[f]
        tri = v[f]
        cr = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        area2 = np.linalg.norm(cr, axis=1)
        span = float(np.max(v.max(axis=0) - v.min(axis=0)))
        bad = np.flatnonzero(area2 <= 1e-14 * span * span)
        if len(bad):
            c = tri[bad[0]].mean(axis=0)
            raise ValueError(f"{name}: {len(bad)} degenerate (zero-area) triangle(s), the "
                             f"first near ({c[0]:.6g}, {c[1]:.6g}, {c[2]:.6g})")
        # edges: each undirected edge must be used by exactly two triangles, once each way
        e = np.stack([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]], axis=1).reshape(-1, 2)
        key = np.sort(e, axis=1)
        uniq, einv, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
        einv = einv.reshape(-1)
        if np.any(counts != 2):
            k = int(np.flatnonzero(counts != 2)[0])
            p = v[uniq[k]].mean(axis=0)
            what = "open (an edge with one triangle)" if counts[k] == 1 else \
                "not a manifold (an edge shared by more than two triangles)"
            raise ValueError(f"{name}: the surface is {what} near ({p[0]:.6g}, {p[1]:.6g}, "
                             f"{p[2]:.6g}); a domain needs a closed, watertight surface")
        forward = e[:, 0] < e[:, 1]
        fw = np.bincount(einv, weights=forward, minlength=len(uniq))
        if np.any(fw != 1):
            k = int(np.flatnonzero(fw != 1)[0])
            p = v[uniq[k]].mean(axis=0)
            raise ValueError(f"{name}: inconsistent orientation: two triangles traverse the "
                             f"edge near ({p[0]:.6g}, {p[1]:.6g}, {p[2]:.6g}) the same way; "
                             "orient the surface consistently")
        volume = float(np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum()
                       / 6.0)
        self.repaired = False
        if volume < 0:  # every normal points inward: flip the triangles
            f = f[:, [0, 2, 1]]
            tri = v[f]
            cr = -cr
            volume = -volume
            self.repaired = True
            e = np.stack([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]], axis=1).reshape(-1, 2)
            einv = np.unique(np.sort(e, axis=1), axis=0, return_inverse=True)[1].reshape(-1)
        self.vertices, self.faces = v, f
        self._tri = np.ascontiguousarray(tri)
        self._volume = volume
        self._area = float(area2.sum() / 2.0)
        self.face_areas = area2 / 2.0
        fn = _normalised(cr)
        self.face_normals = fn
        # pseudonormals: edges (sum of the two faces), vertices (angle-weighted)
        enorm = np.zeros((len(uniq), 3))
        np.add.at(enorm, einv, np.repeat(fn, 3, axis=0))
        vnorm = np.zeros((len(v), 3))
        for j in range(3):
            a = tri[:, (j + 1) % 3] - tri[:, j]
            b = tri[:, (j + 2) % 3] - tri[:, j]
            ang = np.arctan2(np.linalg.norm(np.cross(a, b), axis=1), np.einsum("ij,ij->i", a, b))
            np.add.at(vnorm, f[:, j], ang[:, None] * fn)
        self._enorm, self._vnorm = enorm, vnorm
        self._fedge = np.ascontiguousarray(einv.reshape(-1, 3))
        tlo, thi = tri.min(axis=1), tri.max(axis=1)
        self._bvh = _build_bvh(tlo, thi, tri.mean(axis=1))
        self._tlo, self._thi = tlo, thi
        self.face_tags = (np.full(len(f), "boundary", dtype=object) if face_tags is None
                          else np.asarray(face_tags, dtype=object))
        if len(self.face_tags) != len(f):
            raise ValueError(f"{name}: face_tags needs one tag per triangle")
        if check_intersections:
            self._check_intersections()

    def _check_intersections(self) -> None:
        perm, lo, hi, left, right, start, end = self._bvh
        a, b = _kernels()["crossing"](self._tri, self.faces, self._tlo, self._thi, lo, hi,
                                      left, right, start, end, perm)
        if a >= 0:
            p = self._tri[a].mean(axis=0)
            raise ValueError(f"{self.name}: the surface intersects itself (triangles {a} and "
                             f"{b}, near ({p[0]:.6g}, {p[1]:.6g}, {p[2]:.6g}))")

    # -- the protocol

    @property
    def bounds(self) -> tuple[float, ...]:
        return (*self.vertices.min(axis=0), *self.vertices.max(axis=0))

    @property
    def volume(self) -> float:
        return self._volume

    @property
    def surface_area(self) -> float:
        return self._area

    def tags(self) -> tuple[str, ...]:
        return (*dict.fromkeys(str(t) for t in self.face_tags), "all")

    def nearest(self, points) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(unsigned distance, closest point, triangle, sign +1 inside / −1 outside)."""
        p = np.ascontiguousarray(np.asarray(points, dtype=float).reshape(-1, 3))
        n = len(p)
        dist, q = np.empty(n), np.empty((n, 3))
        face, sign = np.empty(n, dtype=np.int64), np.empty(n)
        if n:
            lo, hi = np.array(self.bounds[:3]), np.array(self.bounds[3:])
            order = np.argsort(_morton(p, np.minimum(p.min(axis=0), lo),
                                       np.maximum(p.max(axis=0), hi)), kind="stable")
            perm, blo, bhi, left, right, start, end = self._bvh
            _kernels()["nearest"](p, order, self._tri, self.faces, blo, bhi, left, right,
                                  start, end, perm, self.face_normals, self._enorm,
                                  self._vnorm, self._fedge, dist, q, face, sign)
        return dist, q, face, sign

    def distance(self, points) -> np.ndarray:
        d, _, _, s = self.nearest(points)
        return np.where(d > 0, s * d, 0.0)

    def project(self, points) -> np.ndarray:
        return self.nearest(points)[1]

    def boundary_sample(self, spacing: float, seed: int = 0) -> BoundarySample:
        """Area-weighted points on the triangles, thinned to a minimum distance of
        0.72 × ``spacing`` (module docstring); normals and tags of their triangles."""
        if not (np.isfinite(spacing) and spacing > 0):
            raise ValueError(f"boundary spacing must be positive, got {spacing!r}")
        rng = np.random.default_rng([seed, 7])
        ncand = max(16, int(np.ceil(_OVERSAMPLE * self._area / spacing**2)))
        cum = np.cumsum(self.face_areas)
        tri_id = np.minimum(np.searchsorted(cum, rng.random(ncand) * cum[-1]), len(cum) - 1)
        r1, r2 = rng.random(ncand), rng.random(ncand)
        s1 = np.sqrt(r1)  # uniform on a triangle: (1 − √r1) a + √r1 (1 − r2) b + √r1 r2 c
        t = self._tri[tri_id]
        cand = ((1 - s1)[:, None] * t[:, 0] + (s1 * (1 - r2))[:, None] * t[:, 1]
                + (s1 * r2)[:, None] * t[:, 2])
        # the vertices first, so that corners and sharp edges keep a particle
        cand = np.vstack([self.vertices, cand]) if len(self.vertices) * spacing**2 < \
            2 * self._area else cand
        vert_tri = np.zeros(len(self.vertices), dtype=np.int64)
        vert_tri[self.faces[:, 0]] = np.arange(len(self.faces))
        ids = np.concatenate([vert_tri, tri_id]) if len(cand) > ncand else tri_id
        r = _THIN * spacing
        lo = cand.min(axis=0)
        dims = np.maximum(1, np.ceil((cand.max(axis=0) - lo) / r).astype(np.int64) + 1)
        keep = _kernels()["thin"](np.ascontiguousarray(cand), r, r * r, lo, dims)
        pts, tid = cand[keep], ids[keep]
        normals = self.face_normals[tid]
        if len(cand) > ncand:  # a vertex keeps its pseudonormal, not one face's normal
            nv = len(self.vertices)
            vk = np.flatnonzero(keep[:nv])
            normals[: len(vk)] = _normalised(self._vnorm[vk])
        tags = {}
        ft = self.face_tags[tid]
        for name in self.tags()[:-1]:
            tags[name] = np.flatnonzero(ft == name)
        tags["all"] = np.arange(len(pts))
        return BoundarySample(pts, normals, tags)


def read_surface(path: str, check_intersections: bool = True) -> SurfaceMesh:
    """A :class:`SurfaceMesh` from a file meshio reads (STL, OBJ, gmsh ``.msh``, …).

    gmsh physical surfaces (``$PhysicalNames`` of dimension 2) become the triangles' tags.

    Raises
    ------
    ValueError
        One line: unreadable file, no triangles, or the surface checks of
        :class:`SurfaceMesh`.
    """
    import meshio

    try:
        mesh = meshio.read(path)
    except Exception as exc:  # meshio raises many types; the user needs one line
        raise ValueError(f"cannot read surface {path!r}: {exc}") from None
    faces, tags = [], []
    names = {int(v[0]): k for k, v in (mesh.field_data or {}).items()
             if len(v) > 1 and int(v[1]) == 2}
    phys = mesh.cell_data.get("gmsh:physical")
    for b, block in enumerate(mesh.cells):
        if block.type != "triangle":
            continue
        faces.append(block.data)
        if phys is not None and names:
            tags.append([names.get(int(t), f"surface{int(t)}") for t in phys[b]])
        else:
            tags.append(["boundary"] * len(block.data))
    if not faces:
        raise ValueError(f"surface {path!r} has no triangles")
    return SurfaceMesh(mesh.points[:, :3], np.vstack(faces),
                       np.concatenate([np.asarray(t, dtype=object) for t in tags]),
                       check_intersections=check_intersections, name=path)


def torus(major: float = 1.0, minor: float = 0.35, nu: int = 400, nv: int = 125
          ) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and outward triangles of a torus about the z axis: nu × nv quads split in
    two (2·nu·nv triangles), for tests and benchmarks."""
    u = 2 * np.pi * np.arange(nu) / nu
    v = 2 * np.pi * np.arange(nv) / nv
    uu, vv = np.meshgrid(u, v, indexing="ij")
    ring = major + minor * np.cos(vv)
    pts = np.column_stack([(ring * np.cos(uu)).ravel(), (ring * np.sin(uu)).ravel(),
                           (minor * np.sin(vv)).ravel()])
    i, j = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
    a = (i * nv + j).ravel()
    b = (((i + 1) % nu) * nv + j).ravel()
    c = (((i + 1) % nu) * nv + (j + 1) % nv).ravel()
    d = (i * nv + (j + 1) % nv).ravel()
    return pts, np.vstack([np.column_stack([a, b, c]), np.column_stack([a, c, d])])
