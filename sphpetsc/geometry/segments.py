"""The nearest of a set of 2D segments to each query point: a bounding-volume tree of the
segments (:func:`sphpetsc.geometry.bvh.build_bvh`) and its compiled (numba) query, with
the inside/outside sign of a closed polygon.

:class:`~sphpetsc.geometry.polygon.Polygon` answers ``distance``, ``project`` and
``boundary_info`` with it. Points are searched in a spatial order, so that each search
starts from its neighbour's nearest segment (a tight first bound).
"""

from __future__ import annotations

import numpy as np

from sphpetsc.geometry.bvh import build_bvh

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
        perm, lo, hi, left, right, start, end = build_bvh(np.minimum(a, b), np.maximum(a, b),
                                                          0.5 * (a + b), _LEAF)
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
            _nearest_kernel()(np.ascontiguousarray(p, dtype=float), _spatial_order(p, bounds),
                              *self._tree, dist, qx, qy, sign, seg)
        return dist, np.column_stack([qx, qy]), sign, self._perm[seg]


def _nearest_kernel():
    """The compiled nearest-segment query (numba, imported on first use: a polygon that is
    never searched does not load numba)."""
    from sphpetsc.geometry.bvh_kernels import nearest_segment_kernel

    return nearest_segment_kernel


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

