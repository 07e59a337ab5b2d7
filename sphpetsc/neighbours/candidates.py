"""The numpy path's k-nearest search: queries grouped by centre, candidates from the cells.

All queries of a centre (a particle's quadrature nodes) share one candidate set: every
particle within a radius R of the centre, gathered from the
:class:`~sphpetsc.neighbours.cells.CellIndex` one row of cells at a time (the cells of a
row are contiguous). The k smallest candidates by (d², id) are the k nearest of all
particles when the ball of radius d_k around the query lies in the candidate disk
(d_k + |q − centre| ≤ R); a query for which that fails is searched again with the KD-tree
(:func:`~sphpetsc.neighbours.knn.k_nearest`, exact), so the answer never depends on which
particles beyond d_k are present. Plain numpy; 2D (the disk is gathered
row by row of a planar grid).
"""

from __future__ import annotations

import time

import numpy as np
from scipy.spatial import cKDTree

from sphpetsc.neighbours import constants
from sphpetsc.neighbours.cells import build_cells, kth_distance
from sphpetsc.neighbours.knn import k_nearest

__all__ = ["CandidateSearch", "disk_candidates"]


def disk_candidates(cells, c: np.ndarray, radius: np.ndarray, k: int) -> np.ndarray:
    """Every particle within ``radius`` of each centre ``c`` (m, 2), as original indices
    padded with n into an (m, K) array (K > k). A centre whose disk holds more than
    :data:`~sphpetsc.neighbours.constants.MAX_CANDIDATES` particles gets none (the caller's
    check then fails)."""
    m = len(c)
    n = len(cells.order)
    cell = cells.cell
    ncx, ncy = int(cells.shape[0]), int(cells.shape[1])
    fx = c[:, 0] - cells.lo[0]
    fy = c[:, 1] - cells.lo[1]
    r0 = np.maximum(np.floor((fy - radius) / cell), 0).astype(np.int64)
    r1 = np.minimum(np.floor((fy + radius) / cell), ncy - 1).astype(np.int64)
    nr = int(max((r1 - r0).max(initial=-1) + 1, 1))
    rows = r0[:, None] + np.arange(nr)
    ok = rows <= r1[:, None]
    ylo = rows * cell
    gap = np.maximum(np.maximum(ylo - fy[:, None], fy[:, None] - (ylo + cell)), 0.0)
    w = np.sqrt(np.maximum(radius[:, None] ** 2 - gap**2, 0.0))
    c0 = np.floor((fx[:, None] - w) / cell)
    c1 = np.floor((fx[:, None] + w) / cell)
    ok &= (gap <= radius[:, None]) & (c1 >= 0) & (c0 <= ncx - 1)
    c0 = np.clip(c0, 0, ncx - 1).astype(np.int64)
    c1 = np.clip(c1, 0, ncx - 1).astype(np.int64)
    base = np.minimum(rows, ncy - 1) * ncx
    first = cells.start[base + c0]
    length = np.where(ok, cells.start[base + c1 + 1] - first, 0)
    total = length.sum(axis=1)
    big = total > constants.MAX_CANDIDATES
    if np.any(big):
        length[big] = 0
        total[big] = 0
    width = max(int(total.max(initial=0)), k) + 1
    cand = np.full((m, width), n, dtype=np.int64)
    lf = length.ravel()
    excl = np.cumsum(lf) - lf
    src = np.repeat(first.ravel() - excl, lf)
    src += np.arange(len(src))
    cand[np.arange(width) < total[:, None]] = cells.order[src]
    return cand


class CandidateSearch:
    """The k nearest of queries grouped around centres (module docstring), over one set of
    source particles.

    ``seconds`` accumulates the time spent searching (the index's build included).
    """

    def __init__(self, points: np.ndarray, ids: np.ndarray, k: int, workers: int = 1):
        t0 = time.perf_counter()
        self.points = points = np.ascontiguousarray(points, dtype=float)
        self.ids = ids = np.asarray(ids)
        self.workers = workers
        self.cells = build_cells(points, ids, k, constants.CANDIDATE_OCCUPANCY)
        # coordinates and ids, padded with one far-away "particle" (index n)
        self._x = np.append(points[:, 0], constants.FAR)
        self._y = np.append(points[:, 1], constants.FAR)
        self._ids = np.append(ids.astype(np.int64), np.iinfo(np.int64).max)
        self._tree = None
        self._bufs: dict = {}
        self.seconds = time.perf_counter() - t0

    @property
    def tree(self) -> cKDTree:
        """The KD-tree of the source particles (built on first use: the fallback search)."""
        if self._tree is None:
            self._tree = cKDTree(self.points)
        return self._tree

    def exact(self, q: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
        """The k nearest of each query (ties by id) by KD-tree, certified (module
        docstring): indices (Q, k) and the squared distance of the k-th (Q,)."""
        t0 = time.perf_counter()
        idx, d2, _ = k_nearest(self.points, self.ids, q, k, self.tree, workers=self.workers,
                               exact=True)
        self.seconds += time.perf_counter() - t0
        return idx, d2[:, -1]

    def _scratch(self, name: str, shape: tuple, dtype=np.float64) -> np.ndarray:
        """A scratch array kept between batches (fresh memory costs page faults)."""
        size = int(np.prod(shape))
        buf = self._bufs.get(name)
        if buf is None or buf.size < size or buf.dtype != dtype:
            buf = np.empty(size, dtype=dtype)
            self._bufs[name] = buf
        return buf[:size].reshape(shape)

    def grouped(self, c: np.ndarray, q: np.ndarray, valid: np.ndarray, k: int):
        """The k nearest of every valid query of one batch of centres.

        Parameters
        ----------
        c : ndarray, shape (m, 2)
            The centres.
        q : ndarray, shape (m, p, 2)
            The queries of each centre.
        valid : ndarray of bool, shape (m, p)
        k : int

        Returns
        -------
        rows : ndarray of int, shape (Q,)
            The valid queries' positions in ``q.reshape(-1, 2)`` (row-major).
        indices : ndarray of int, shape (Q, k)
            Their k nearest (in candidate order where d² ties are settled by id).
        px, py : ndarray, shape (Q, k)
            The offsets p − q of those neighbours (computed as every rank computes them).
        dk : ndarray, shape (Q,)
            The k-th distance.
        """
        t0 = time.perf_counter()
        m, p = valid.shape
        off = q - c[:, None, :]
        rq = np.hypot(off[..., 0], off[..., 1])  # (m, p) distance of each query to its centre
        radius = (np.where(valid, rq, 0.0).max(axis=1)
                  + constants.CANDIDATE_BETA * kth_distance(self.cells, c, k))
        radius = np.where(np.isfinite(radius), radius, 0.0)
        cand = disk_candidates(self.cells, c, radius, k)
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
        self.seconds += time.perf_counter() - t0
        if not good.all():
            bad = np.flatnonzero(~good)
            qb = q.reshape(-1, 2)[rows[bad]]
            bidx, bd2 = self.exact(qb, k)
            idx[bad] = bidx
            px[bad] = self.points[bidx, 0] - qb[:, 0, None]
            py[bad] = self.points[bidx, 1] - qb[:, 1, None]
            dk[bad] = np.sqrt(bd2)
        return rows, idx, px, py, dk
