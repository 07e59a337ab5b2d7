"""The k nearest particles of query points by KD-tree, ties at equal distance broken by id.

On a lattice many neighbours are equidistant, and which of them a KD-tree returns depends
on the storage order; sorting ``k + extra`` candidates by (squared distance, global id)
makes the choice a property of the particles. With ``exact``, a query whose k-th distance
is not below the farthest candidate's (a tie may lie beyond the candidates) is asked again
for twice as many, until none can.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from sphpetsc.neighbours import constants

__all__ = ["k_nearest"]


def k_nearest(points: np.ndarray, ids: np.ndarray, q: np.ndarray, k: int,
              tree: cKDTree | None = None, extra: int | None = None, workers: int = 1,
              exact: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The k nearest of ``points`` (n, d) to each query of ``q`` (Q, d), by (d², id).

    Parameters
    ----------
    points : ndarray, shape (n, d)
    ids : ndarray, shape (n,)
        Global ids: the tie-break at equal squared distance.
    q : ndarray, shape (Q, d)
    k : int
    tree : cKDTree, optional
        ``cKDTree(points)``, prebuilt (callers that query in batches reuse one).
    extra : int, optional
        Candidates beyond k (default :data:`~sphpetsc.neighbours.constants.EXTRA`).
    workers : int
        Threads of the tree query.
    exact : bool
        Widen a query until no particle beyond its candidates can tie (module docstring).

    Returns
    -------
    indices : ndarray of int, shape (Q, k)
        Sorted by squared distance, then id.
    d2 : ndarray, shape (Q, k)
        Their squared distances, computed here as Σ (p − q)² (the same bits whatever the
        tree did).
    radius : ndarray, shape (Q,)
        The tree's distance of the farthest candidate asked for.

    Examples
    --------
    >>> pts = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [3.0, 0.0]])
    >>> k_nearest(pts, np.array([7, 5, 6, 0]), np.zeros((1, 2)), 2)[0].tolist()
    [[1, 2]]
    """
    points = np.asarray(points, dtype=float)
    q = np.asarray(q, dtype=float)
    tree = cKDTree(points) if tree is None else tree
    n = len(points)
    extra = constants.EXTRA if extra is None else extra
    kk = min(k + extra, n)
    out = np.empty((len(q), k), dtype=np.int64)
    out_d2 = np.empty((len(q), k))
    radius = np.empty(len(q))
    todo = np.arange(len(q))
    while len(todo):
        dist, idx = tree.query(q[todo], k=kk, workers=workers)
        dist, idx = dist.reshape(len(todo), kk), idx.reshape(len(todo), kk)
        # recompute squared distances here: the same bits on every rank for the same points
        d2 = np.sum((points[idx] - q[todo, None, :]) ** 2, axis=2)
        order = np.lexsort((ids[idx], d2), axis=-1)[:, :k]
        idx = np.take_along_axis(idx, order, axis=1)
        d2 = np.take_along_axis(d2, order, axis=1)
        done = slice(None)
        if exact and kk < n:
            done = np.sqrt(d2[:, -1]) < dist[:, -1] * (1.0 - 1e-12)
        out[todo[done]] = idx[done]
        out_d2[todo[done]] = d2[done]
        radius[todo[done]] = dist[done, -1]
        todo = todo[~done] if exact and kk < n else todo[:0]
        kk = min(2 * kk, n)
    return out, out_d2, radius
