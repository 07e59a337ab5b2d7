"""The numba kernels of :mod:`sphpetsc.geometry.surface` (3D triangle surfaces): the
closest point on a triangle, the nearest-triangle search over a bounding-volume
hierarchy, the segment–triangle crossing test, the minimum-distance thinning, and the
BVH itself (median splits along the longest axis, leaves of :data:`LEAF` triangles).
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["LEAF", "build_bvh", "closest", "crossing_kernel", "kernels", "morton_keys",
           "nearest_kernel", "seg_tri", "thin_kernel"]

LEAF = 4  # triangles per leaf of the BVH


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


def kernels() -> dict:
    """The compiled kernels by name."""
    return {"nearest": nearest_kernel, "crossing": crossing_kernel, "thin": thin_kernel}


# ---------------------------------------------------------------------------- the BVH


def morton_keys(c: np.ndarray, lo: np.ndarray, hi: np.ndarray, bits: int = 21) -> np.ndarray:
    """63-bit Morton keys of points in the box [lo, hi] (21 bits per axis)."""
    span = np.where(hi > lo, hi - lo, 1.0)
    g = np.clip(((c - lo) / span * ((1 << bits) - 1)).astype(np.uint64), 0, (1 << bits) - 1)
    key = np.zeros(len(c), dtype=np.uint64)
    for b in range(bits):
        for a in range(3):
            key |= ((g[:, a] >> np.uint64(b)) & np.uint64(1)) << np.uint64(3 * b + a)
    return key


def build_bvh(tlo: np.ndarray, thi: np.ndarray, centroid: np.ndarray):
    """A BVH over the triangles: each node's range split at the median centroid along
    its longest axis, down to leaves of :data:`LEAF`; boxes bottom-up.

    (Morton order with the index ranges halved builds faster but searched 1.7× slower:
    2.27 against 1.31 CPU s for 2·10⁵ queries on a 10⁵-triangle torus.)"""
    m = len(tlo)
    perm = np.arange(m)
    start, end, left, right = [0], [m], [-1], [-1]
    i = 0
    while i < len(start):  # breadth first: children get larger indices than parents
        s, e = start[i], end[i]
        if e - s > LEAF:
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
