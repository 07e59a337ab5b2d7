"""The compiled (numba) k-nearest search over the cell index, one query at a time.

Each query gathers the square block of cells that covers a disk of radius r₀ = β·(the
k-th distance estimated from the cell counts: a block of cells around the query, its
particle count from the summed-area table), keeps the k smallest (d², id) by insertion,
and certifies the answer: every particle outside the block is farther than the block's
inner gap, so d_k < gap proves the k are the k nearest of *all* particles. When that
fails the block is regrown to d_k (or doubled while it holds fewer than k). Squared
distances are computed as (p_x − q_x)² + (p_y − q_y)², in that order and without
contraction, so they carry the same bits as the numpy path's. The k come out in (d², id)
order, which does not depend on how the particles are stored. 2D.
"""

from __future__ import annotations

import numpy as np

from sphpetsc.neighbours.cells import CellIndex, build_cells
from sphpetsc.neighbours.constants import BLOCK_BETA, BLOCK_OCCUPANCY
from sphpetsc.neighbours.jit import kernel

__all__ = ["first_radius_fallback", "k_nearest", "nearest_lists", "nearest_of_points"]


def first_radius_fallback(cells: CellIndex, k: int, beta: float) -> float:
    """The first radius where the density block of a query is empty: the estimate from
    the global mean spacing."""
    n = len(cells.points)
    span = cells.cell * float(cells.shape.max())
    return float(beta * span * np.sqrt(k / (np.pi * n)) + cells.cell)


@kernel(error_model="numpy")
def k_nearest(cells, qx, qy, k, beta, fallback, bd2, bslot, idx, z):
    """The k nearest particles of (qx, qy) by (d², id) (module docstring): their d², slots
    in the cell order, original indices (into ``bd2``, ``bslot``, ``idx`` (k,)) and offsets
    p − q scaled by the k-th distance d_k (what a fit centred at the query needs) into the
    rows of ``z`` (2, k). The
    first block radius is β · the k-th neighbour distance estimated from the particle count
    in the block of cells around the query (``fallback`` where that block is empty,
    :func:`first_radius_fallback`). Returns d_k.

    One function, without calls: a kernel that passes arrays on to other functions pays
    numba's reference counts of them on every call (docs/results/compiled_kernel)."""
    lox, loy, cell = cells.lo[0], cells.lo[1], cells.cell
    ncx, ncy, slack = cells.shape[0], cells.shape[1], cells.slack
    start, pts, sid = cells.start, cells.points, cells.ids
    # the first radius, from the count in the density block of (2·block + 1)² cells
    block, sat = cells.block, cells.sat
    cx = min(max(int(np.floor((qx - lox) / cell)), 0), ncx - 1)
    cy = min(max(int(np.floor((qy - loy) / cell)), 0), ncy - 1)
    x0, x1 = max(cx - block, 0), min(cx + block + 1, ncx)
    y0, y1 = max(cy - block, 0), min(cy + block + 1, ncy)
    count = sat[y1, x1] - sat[y0, x1] - sat[y1, x0] + sat[y0, x0]
    r = fallback
    if count > 0.0:
        r = beta * np.sqrt(k * ((2 * block + 1) * cell) ** 2 / (np.pi * count))
    while True:
        cx0 = int(np.floor((qx - r - lox) / cell))
        cx1 = int(np.floor((qx + r - lox) / cell))
        cy0 = int(np.floor((qy - r - loy) / cell))
        cy1 = int(np.floor((qy + r - loy) / cell))
        # the gap: no particle outside the block lies nearer to q than this
        gap = np.inf
        if cx0 > 0:
            gap = min(gap, qx - (lox + cx0 * cell))
        if cx1 < ncx - 1:
            gap = min(gap, lox + (cx1 + 1) * cell - qx)
        if cy0 > 0:
            gap = min(gap, qy - (loy + cy0 * cell))
        if cy1 < ncy - 1:
            gap = min(gap, loy + (cy1 + 1) * cell - qy)
        cx0, cx1 = max(cx0, 0), min(cx1, ncx - 1)
        cy0, cy1 = max(cy0, 0), min(cy1, ncy - 1)
        found = 0
        last = np.inf
        for cy in range(cy0, cy1 + 1):
            base = cy * ncx
            for j in range(start[base + cx0], start[base + cx1 + 1]):
                dx = pts[j, 0] - qx
                dy = pts[j, 1] - qy
                d2 = dx * dx + dy * dy
                if d2 > last:
                    continue
                if d2 == last and sid[j] > sid[bslot[k - 1]]:
                    continue
                if found < k:
                    pos = found
                    found += 1
                else:
                    pos = k - 1
                # insertion: shift the larger (d², id) up by one (ids only read on a tie)
                while pos > 0 and (bd2[pos - 1] > d2 or (bd2[pos - 1] == d2
                                                         and sid[bslot[pos - 1]] > sid[j])):
                    bd2[pos] = bd2[pos - 1]
                    bslot[pos] = bslot[pos - 1]
                    pos -= 1
                bd2[pos] = d2
                bslot[pos] = j
                if found == k:
                    last = bd2[k - 1]
        if found == k:
            dk = np.sqrt(bd2[k - 1])
            if gap == np.inf or dk < gap * (1.0 - 1e-12) - slack:
                order = cells.order
                for m in range(k):
                    j = bslot[m]
                    idx[m] = order[j]
                    z[0, m] = (pts[j, 0] - qx) / dk  # p − q as in the search: the same bits
                    z[1, m] = (pts[j, 1] - qy) / dk
                return dk
            r = max(dk * (1.0 + 1e-9) + 4.0 * slack, 1.001 * r)
        else:
            r = 2.0 * r + cell


@kernel(error_model="numpy")
def nearest_lists(cells, q, k, beta, fallback, out_idx):
    """:func:`k_nearest` of every query of ``q`` (Q, 2): the original indices (Q, k) of
    its k nearest, in (d², id) order."""
    bd2, slots = np.empty(k), np.empty(k, dtype=np.int64)
    idx, z = np.empty(k, dtype=np.int64), np.empty((2, k))
    for i in range(q.shape[0]):
        k_nearest(cells, q[i, 0], q[i, 1], k, beta, fallback, bd2, slots, idx, z)
        for m in range(k):
            out_idx[i, m] = idx[m]


def nearest_of_points(points: np.ndarray, ids: np.ndarray, k: int) -> np.ndarray:
    """The k nearest of every particle among ``points`` (n, 2) (itself included), by
    (d², id), through one cell index: indices (n, k)."""
    points = np.ascontiguousarray(points, dtype=float)
    cells = build_cells(points, ids, k, BLOCK_OCCUPANCY)
    idx = np.empty((len(points), k), dtype=np.int64)
    fallback = first_radius_fallback(cells, k, BLOCK_BETA)
    nearest_lists(cells, points, int(k), BLOCK_BETA, fallback, idx)
    return idx
