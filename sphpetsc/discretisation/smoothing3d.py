"""The local smoothing length in 3D, as :mod:`sphpetsc.discretisation.smoothing`'s
``local`` rule is in 2D.

s_i = (V_i / k)^{1/3} with V_i the volume of the ball of radius r_k (the k-th nearest
neighbour's distance) that lies in D, the ball cut by the tangent plane at distance
dist(x_i, ∂D) (so a particle next to ∂D is not taken for a sparse one); then
:data:`LOCAL_PASSES` passes of the weighted mean over the same neighbours with weight
(1 − d²/r_k²)², so that neighbouring lengths differ little. h_i = κ s_i.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

__all__ = ["LOCAL_NEIGHBOURS3D", "LOCAL_PASSES", "local_spacing3d"]

#: Neighbours of the estimate (a cubic lattice of step dx gives s ≈ dx with 32).
LOCAL_NEIGHBOURS3D = 32
LOCAL_PASSES = 3


def local_spacing3d(points: np.ndarray, centres: np.ndarray, dist: np.ndarray,
                    k: int = LOCAL_NEIGHBOURS3D, passes: int = LOCAL_PASSES) -> np.ndarray:
    """Local spacings s_i at ``centres`` (module docstring).

    Parameters
    ----------
    points : ndarray (n, 3)
        Every particle (interior and boundary).
    centres : ndarray (m, 3)
        Where s is wanted (the interior particles), with ``dist`` (m,) their distances
        to ∂D.
    """
    tree = cKDTree(points)
    d, _ = tree.query(centres, k + 1)  # the centre itself is its own first neighbour
    r = d[:, -1]
    cap = np.clip(r - dist, 0.0, 2 * r)  # height of the part of the ball beyond ∂D
    vol = 4.0 / 3.0 * np.pi * r**3 - np.pi * cap**2 * (3 * r - cap) / 3.0
    s = np.cbrt(vol / k)
    # smooth over the centres' own neighbourhoods (among the centres)
    ctree = cKDTree(centres)
    dc, ic = ctree.query(centres, k + 1)
    w = np.clip(1.0 - (dc / np.maximum(dc[:, -1:], 1e-300)) ** 2, 0.0, None) ** 2
    for _ in range(passes):
        s = (w * s[ic]).sum(axis=1) / w.sum(axis=1)
    return s
