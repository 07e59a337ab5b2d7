"""The linear rules' algebra and the paper's rule ``nearest3`` (METHOD.md eqs. 16–18).

``nearest3`` interpolates linearly on the three particles nearest to q (ties by global
id), with the barycentric coefficients of eqs. (16)–(18). If the three are collinear (a
zero-area triangle), the third is replaced by the next-nearest particle that is not
collinear with the first two (among the 8 nearest); if all 8 are, a ``ValueError`` is
raised. q need not lie in the triangle: then the rule extrapolates (coefficients < 0).
2D (triangles).
"""

from __future__ import annotations

import time

import numpy as np
from scipy.spatial import cKDTree

from sphpetsc.fit.protocol import Interpolation, Interpolator
from sphpetsc.neighbours.knn import k_nearest

__all__ = ["Nearest3Interpolator", "barycentric"]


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



class Nearest3Interpolator(Interpolator):
    """The paper's rule: linear interpolation on the three nearest particles."""

    name = "nearest3"

    def __init__(self, points: np.ndarray, ids: np.ndarray, workers: int = 1):
        if len(points) < 3:
            raise ValueError("nearest3 interpolation needs at least 3 particles")
        self.points, self.ids, self.workers = points, ids, workers
        self.tree = cKDTree(points)

    def __call__(self, q: np.ndarray) -> Interpolation:
        q = np.asarray(q, dtype=float)
        kk = min(8, len(self.points))
        t0 = time.perf_counter()
        idx, d2, reach = k_nearest(self.points, self.ids, q, kk, self.tree, workers=self.workers)
        self.search_seconds += time.perf_counter() - t0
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

