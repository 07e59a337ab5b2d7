"""The compiled (numba) steps of the local smoothing length
(:func:`~sphpetsc.discretisation.smoothing.local_spacing`): the neighbours' weights in
global-id order, and the averaging passes, over neighbour lists of any dimension, without
temporaries of the lists' size.

Each computes what the numpy expressions of the module docstring of
:mod:`sphpetsc.discretisation.smoothing` compute, in the same order and without fused or
reassociated operations, so the values carry the same bits: squared distances
Σ_a (p_a − x_a)², w = max(1 − d²/r_k², 0)², the lists sorted by (global id, zero weights
last) with a stable sort, the sums over a list in that order.
"""

from __future__ import annotations

import numpy as np

from sphpetsc.neighbours.jit import kernel

__all__ = ["neighbour_weights", "smoothing_passes"]


@kernel()
def neighbour_weights(points, nb, ids, w, r2):
    """For every point i with neighbour list ``nb[i]`` (K, itself included): r_k² into
    ``r2[i]`` (the largest squared distance), the weights (1 − d²/r_k²)² (0 beyond r_k)
    into ``w[i]``, and both lists sorted in place by the global id of the neighbour, the
    zero weights last (stable)."""
    n, kk = nb.shape
    d = points.shape[1]
    key = np.empty(kk, dtype=np.int64)
    big = np.iinfo(np.int64).max
    for i in range(n):
        top = 0.0
        for c in range(kk):
            t = 0.0
            for a in range(d):
                diff = points[nb[i, c], a] - points[i, a]
                t += diff * diff
            w[i, c] = t
            top = max(top, t)
        r2[i] = top
        for c in range(kk):
            x = 1.0 - w[i, c] / top
            x = x if x > 0.0 else 0.0
            w[i, c] = x * x
            key[c] = ids[nb[i, c]] if w[i, c] > 0 else big
        for c in range(1, kk):  # stable insertion sort by key
            kc, jc, wc = key[c], nb[i, c], w[i, c]
            b = c
            while b > 0 and key[b - 1] > kc:
                key[b] = key[b - 1]
                nb[i, b] = nb[i, b - 1]
                w[i, b] = w[i, b - 1]
                b -= 1
            key[b] = kc
            nb[i, b] = jc
            w[i, b] = wc


@kernel()
def smoothing_passes(points, nb, w, s, reach, passes):
    """``passes`` averages s_i ← Σ_c w_ic s_nb(ic) / Σ_c w_ic over the sorted lists (all
    from the previous pass), and the reach R_i ← max(R_i, max_c d_ic + R_nb(ic)) with
    them; ``s`` and ``reach`` (n,) are updated in place."""
    n, kk = nb.shape
    d = points.shape[1]
    wsum = np.zeros(n)
    for i in range(n):
        for c in range(kk):
            wsum[i] += w[i, c]
    s_old, r_old = np.empty(n), np.empty(n)
    for _ in range(passes):
        s_old[:] = s
        r_old[:] = reach
        for i in range(n):
            acc = 0.0
            far = -np.inf
            for c in range(kk):
                j = nb[i, c]
                acc += w[i, c] * s_old[j]
                t = 0.0
                for a in range(d):
                    diff = points[j, a] - points[i, a]
                    t += diff * diff
                far = max(far, np.sqrt(t) + r_old[j])
            s[i] = acc / wsum[i]
            reach[i] = max(r_old[i], far)
