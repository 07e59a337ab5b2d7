"""The nearest of a set of 2D segments to each query point: a bounding-volume tree of the
segments and its compiled (numba) query, with the inside/outside sign of a closed polygon.

:class:`~sphpetsc.geometry.polygon.Polygon` answers ``distance``, ``project`` and
``boundary_info`` with it. Points are searched in a spatial order, so that each search
starts from its neighbour's nearest segment (a tight first bound).
"""

from __future__ import annotations

import numpy as np

__all__ = ["SegmentTree"]

_LEAF = 4  # segments per leaf of the bounding-volume tree


class SegmentTree:
    """The segments a[k] → b[k] of closed loops, with the domain on the left of each.

    Parameters
    ----------
    a, b : ndarray, shape (m, 2)
        Start and end of each segment.
    previous, following : ndarray of int, shape (m,)
        The segment before and after each one in its loop (for the sign at a vertex).
    """

    def __init__(self, a: np.ndarray, b: np.ndarray, previous: np.ndarray,
                 following: np.ndarray):
        perm, lo, hi, left, right, start, end = _build_tree(a, b)
        where = np.empty_like(perm)
        where[perm] = np.arange(len(perm))
        self._perm = perm
        a, b = a[perm], b[perm]
        self._tree = (np.ascontiguousarray(a[:, 0]), np.ascontiguousarray(a[:, 1]),
                      np.ascontiguousarray(b[:, 0]), np.ascontiguousarray(b[:, 1]),
                      where[previous[perm]], where[following[perm]],
                      lo, hi, left, right, start, end)

    def nearest(self, points: np.ndarray, bounds) -> tuple[np.ndarray, np.ndarray,
                                                           np.ndarray, np.ndarray]:
        """For points (n, 2) in the box ``bounds``: the distance to the nearest segment,
        the nearest point on it, ±1 for inside / outside the loops, and its index."""
        p = points
        n = len(p)
        dist, qx, qy, sign = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
        seg = np.zeros(n, dtype=np.int64)
        if n:
            _nearest_kernel()(np.ascontiguousarray(p[:, 0]), np.ascontiguousarray(p[:, 1]),
                              _spatial_order(p, bounds), *self._tree, dist, qx, qy, sign,
                              seg)
        return dist, np.column_stack([qx, qy]), sign, self._perm[seg]


def _build_tree(a: np.ndarray, b: np.ndarray):
    """A bounding-volume tree over segments a→b: (perm, lo, hi, left, right, start, end)."""
    m = len(a)
    mid = 0.5 * (a + b)
    perm = np.arange(m)
    lo, hi, left, right, start, end = [], [], [], [], [], []
    segmin, segmax = np.minimum(a, b), np.maximum(a, b)

    def node(s: int, e: int) -> int:
        k = len(lo)
        idx = perm[s:e]
        lo.append(segmin[idx].min(axis=0))
        hi.append(segmax[idx].max(axis=0))
        left.append(-1)
        right.append(-1)
        start.append(s)
        end.append(e)
        return k

    root = node(0, m)
    stack = [root]
    while stack:
        k = stack.pop()
        s, e = start[k], end[k]
        if e - s <= _LEAF:
            continue
        idx = perm[s:e]
        ext = mid[idx].max(axis=0) - mid[idx].min(axis=0)
        axis = int(np.argmax(ext))
        half = (e - s) // 2
        order = np.argpartition(mid[idx, axis], half)
        perm[s:e] = idx[order]
        left[k] = node(s, s + half)
        right[k] = node(s + half, e)
        stack.extend([left[k], right[k]])
    return (perm, np.array(lo), np.array(hi), np.array(left, dtype=np.int64),
            np.array(right, dtype=np.int64), np.array(start, dtype=np.int64),
            np.array(end, dtype=np.int64))


_NEAREST = None


def _nearest_kernel():
    """The compiled nearest-segment query (numba, compiled once and cached on disk)."""
    global _NEAREST
    if _NEAREST is None:
        import numba

        @numba.njit(inline="always", cache=True)
        def closest(x, y, ax, ay, bx, by):
            """The nearest point of segment a→b to (x, y): t along it, the point, d²."""
            ex, ey = bx - ax, by - ay
            ll = ex * ex + ey * ey
            t = ((x - ax) * ex + (y - ay) * ey) / ll if ll > 0 else 0.0
            t = min(1.0, max(0.0, t))
            cx, cy = ax + t * ex, ay + t * ey
            return t, cx, cy, (x - cx) ** 2 + (y - cy) ** 2

        @numba.njit(cache=True, nogil=True)
        def nearest(px, py, order, ax, ay, bx, by, prv, nxt, lo, hi, left, right, start, end,
                    dist, qx, qy, sign, seg):
            stack = np.empty(128, dtype=np.int64)
            prev = 0
            for ii in range(order.size):
                i = order[ii]
                x, y = px[i], py[i]
                # the previous point's nearest segment bounds this one's distance
                bt, bqx, bqy, best = closest(x, y, ax[prev], ay[prev], bx[prev], by[prev])
                bseg = prev
                stack[0] = 0
                top = 1
                while top > 0:
                    top -= 1
                    k = stack[top]
                    ddx = max(lo[k, 0] - x, 0.0, x - hi[k, 0])
                    ddy = max(lo[k, 1] - y, 0.0, y - hi[k, 1])
                    if ddx * ddx + ddy * ddy >= best:
                        continue
                    if left[k] < 0:
                        for s in range(start[k], end[k]):
                            t, cx, cy, d2 = closest(x, y, ax[s], ay[s], bx[s], by[s])
                            if d2 < best:
                                best, bqx, bqy, bseg, bt = d2, cx, cy, s, t
                        continue
                    lch, rch = left[k], right[k]
                    dlx = max(lo[lch, 0] - x, 0.0, x - hi[lch, 0])
                    dly = max(lo[lch, 1] - y, 0.0, y - hi[lch, 1])
                    drx = max(lo[rch, 0] - x, 0.0, x - hi[rch, 0])
                    dry = max(lo[rch, 1] - y, 0.0, y - hi[rch, 1])
                    dl, dr = dlx * dlx + dly * dly, drx * drx + dry * dry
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

        _NEAREST = nearest
    return _NEAREST


def _spatial_order(p: np.ndarray, bounds) -> np.ndarray:
    """An order of the points along the rows of a grid of about one point per cell,
    snaking, so that consecutive points are near each other (the previous nearest
    segment is then a tight first bound)."""
    n = len(p)
    if n < 64:
        return np.arange(n)
    x0, y0, x1, y1 = bounds
    w = max(x1 - x0, y1 - y0, 1e-300)
    cells = max(1, int(np.sqrt(n)))
    ix = np.clip(((p[:, 0] - x0) / w * cells).astype(np.int64), -1, cells)
    iy = np.clip(((p[:, 1] - y0) / w * cells).astype(np.int64), -1, cells)
    ix = np.where(iy % 2 == 0, ix, cells - ix)  # snake: neighbours across row ends too
    return np.argsort((iy + 1) * (cells + 3) + ix + 1, kind="stable")

