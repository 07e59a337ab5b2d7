"""The numba kernels of the searches over a bounding-volume hierarchy
(:func:`sphpetsc.geometry.bvh.build_bvh`): :func:`box_gap2`, the squared distance from a
query point to a node's box, which every search prunes with; the nearest-segment query of
:class:`~sphpetsc.geometry.segments.SegmentTree` (2D polygons); and for
:mod:`sphpetsc.geometry.surface` (3D triangle surfaces) the closest point on a triangle,
the nearest-triangle search (leaves of :data:`LEAF` triangles), the segment–triangle
crossing test, the minimum-distance thinning, and the Morton keys that order the queries.

One module on purpose: numba's disk cache of a kernel is refreshed when the kernel's own
file changes, not when a function it inlines from another file does, so the kernels stay
with the :func:`box_gap2` they inline.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["LEAF", "box_gap2", "closest", "closest_on_segment", "crossing_kernel", "kernels",
           "morton_keys", "nearest_kernel", "nearest_segment_kernel", "seg_tri", "thin_kernel"]

LEAF = 4  # triangles per leaf of the BVH


# ---------------------------------------------------------------------------- numba kernels


@njit(cache=True, inline="always")
def box_gap2(lo, hi, k, pt):
    """The squared distance from the point ``pt`` (a tuple of its d coordinates) to the box
    [lo[k], hi[k]] (0 inside). A tuple, not an array row: its length is known when the
    kernel is compiled, so the loop unrolls (a row of an (n, d) array measured 10–30 %
    slower searches)."""
    g = 0.0
    for a in range(len(pt)):
        e = max(lo[k, a] - pt[a], 0.0, pt[a] - hi[k, a])
        g += e * e
    return g


# ---------------------------------------------------------------------------- 2D segments


@njit(inline="always", cache=True)
def closest_on_segment(x, y, ax, ay, bx, by):
    """The nearest point of segment a→b to (x, y): t along it, the point, d²."""
    ex, ey = bx - ax, by - ay
    ll = ex * ex + ey * ey
    t = ((x - ax) * ex + (y - ay) * ey) / ll if ll > 0 else 0.0
    t = min(1.0, max(0.0, t))
    cx, cy = ax + t * ex, ay + t * ey
    return t, cx, cy, (x - cx) ** 2 + (y - cy) ** 2


@njit(cache=True, nogil=True)
def nearest_segment_kernel(p, order, ax, ay, bx, by, prv, nxt, lo, hi, left, right, start,
                           end, dist, qx, qy, sign, seg):
    """For every query point p[i] (in ``order``): the distance to the nearest segment,
    the nearest point, ±1 inside / outside the loops and the segment (tree order)."""
    stack = np.empty(128, dtype=np.int64)
    prev = 0
    for ii in range(order.size):
        i = order[ii]
        x, y = p[i, 0], p[i, 1]
        pt = (x, y)
        # the previous point's nearest segment bounds this one's distance
        bt, bqx, bqy, best = closest_on_segment(x, y, ax[prev], ay[prev], bx[prev], by[prev])
        bseg = prev
        stack[0] = 0
        top = 1
        while top > 0:
            top -= 1
            k = stack[top]
            if box_gap2(lo, hi, k, pt) >= best:
                continue
            if left[k] < 0:
                for s in range(start[k], end[k]):
                    t, cx, cy, d2 = closest_on_segment(x, y, ax[s], ay[s], bx[s], by[s])
                    if d2 < best:
                        best, bqx, bqy, bseg, bt = d2, cx, cy, s, t
                continue
            lch, rch = left[k], right[k]
            dl, dr = box_gap2(lo, hi, lch, pt), box_gap2(lo, hi, rch, pt)
            # the nearer child is searched first (pushed last); far ones are skipped
            if dl <= dr:
                if dr < best:
                    stack[top] = rch
                    top += 1
                if dl < best:
                    stack[top] = lch
                    top += 1
            else:
                if dl < best:
                    stack[top] = lch
                    top += 1
                if dr < best:
                    stack[top] = rch
                    top += 1
        prev = bseg
        dist[i] = np.sqrt(best)
        qx[i] = bqx
        qy[i] = bqy
        # inside/outside from the nearest feature (the domain is left of every
        # edge): an edge's side, or at a vertex the sum of its two edges' outward
        # normals (the pseudo-normal)
        s = bseg
        ex, ey = bx[s] - ax[s], by[s] - ay[s]
        if 0.0 < bt < 1.0:
            side = ex * (y - ay[s]) - ey * (x - ax[s])
        else:
            o = prv[s] if bt <= 0.0 else nxt[s]
            fx, fy = bx[o] - ax[o], by[o] - ay[o]
            l1 = np.sqrt(ex * ex + ey * ey)
            l2 = np.sqrt(fx * fx + fy * fy)
            nx = ey / l1 + fy / l2
            ny = -ex / l1 - fx / l2
            side = -((x - bqx) * nx + (y - bqy) * ny)
        sign[i] = 1.0 if side > 0.0 else -1.0
        seg[i] = bseg


# ---------------------------------------------------------------------------- 3D triangles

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
        pt = (px, py, pz)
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
            if box_gap2(lo, hi, k, pt) >= best:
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
            dl = box_gap2(lo, hi, lch, pt)
            dr = box_gap2(lo, hi, rch, pt)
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


def kernels() -> dict:
    """The compiled kernels by name."""
    return {"nearest": nearest_kernel, "crossing": crossing_kernel, "thin": thin_kernel}


# ---------------------------------------------------------------------------- query order


def morton_keys(c: np.ndarray, lo: np.ndarray, hi: np.ndarray, bits: int = 21) -> np.ndarray:
    """63-bit Morton keys of points in the box [lo, hi] (21 bits per axis)."""
    span = np.where(hi > lo, hi - lo, 1.0)
    g = np.clip(((c - lo) / span * ((1 << bits) - 1)).astype(np.uint64), 0, (1 << bits) - 1)
    key = np.zeros(len(c), dtype=np.uint64)
    for b in range(bits):
        for a in range(3):
            key |= ((g[:, a] >> np.uint64(b)) & np.uint64(1)) << np.uint64(3 * b + a)
    return key
