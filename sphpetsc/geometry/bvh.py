"""The bounding-volume hierarchy of the nearest-primitive searches, in any dimension: the 2D
segments of a polygon (:mod:`sphpetsc.geometry.segments`) and the triangles of a closed
surface (:mod:`sphpetsc.geometry.surface`).

:func:`build_bvh` splits each node's range of primitives at the median centroid along the
longest axis of its centroids, down to leaves of ``leaf`` primitives, and bounds each node
by the boxes of its primitives (plain numpy). The compiled searches over it are in
:mod:`sphpetsc.geometry.bvh_kernels` (the box test they share, the 2D segments' query
and the triangles').
"""

from __future__ import annotations

import numpy as np

__all__ = ["build_bvh"]


def build_bvh(lo: np.ndarray, hi: np.ndarray, centroid: np.ndarray, leaf: int):
    """A BVH over primitives with boxes [lo, hi] (m, d) and centroids (m, d).

    Each node's range of ``perm`` is split at the median centroid along its longest axis
    (``numpy.argpartition``), down to ranges of at most ``leaf``; node boxes are made
    bottom-up. Nodes are numbered breadth first (children after their parents; the root
    is 0).

    (Morton order with the index ranges halved builds faster but searched 1.7× slower:
    2.27 against 1.31 CPU s for 2·10⁵ queries on a 10⁵-triangle torus.)

    Returns
    -------
    perm, lo, hi, left, right, start, end
        The primitives in tree order; per node its box, its children (−1 at a leaf) and
        its range [start, end) of ``perm``.
    """
    m, d = np.shape(lo)
    perm = np.arange(m)
    start, end, left, right = [0], [m], [-1], [-1]
    i = 0
    while i < len(start):  # breadth first: children get larger indices than parents
        s, e = start[i], end[i]
        if e - s > leaf:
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
    blo = np.empty((len(start), d))
    bhi = np.empty((len(start), d))
    leaves = np.flatnonzero(left < 0)
    # leaves partition perm: their boxes by reduceat in range order, then parents
    order = leaves[np.argsort(start[leaves])]
    blo[order] = np.minimum.reduceat(lo[perm], start[order], axis=0)
    bhi[order] = np.maximum.reduceat(hi[perm], start[order], axis=0)
    for k in np.flatnonzero(left >= 0)[::-1]:
        blo[k] = np.minimum(blo[left[k]], blo[right[k]])
        bhi[k] = np.maximum(bhi[left[k]], bhi[right[k]])
    return perm, blo, bhi, left, right, start, end
