"""Disordered particle sets in a 3D domain, the 3D forms of
:mod:`sphpetsc.studies.particle_sets`' ``random`` and ``clustered``.

Interior points (n, 3) strictly inside D, at least ``GAP`` mean spacings from ∂D, by
rejection from the bounding box with a seeded generator (the boundary particles are the
domain's own: :func:`sphpetsc.particles.arrays.from_arrays`):

``random``
    Uniform random points: clumps and voids of every size.
``clustered``
    12 Gaussian clumps of standard deviation 2–8 % of the domain's size over a uniform
    background of a third of the points.
"""

from __future__ import annotations

import numpy as np

__all__ = ["GAP", "SETS3D", "particle_set3d"]

GAP = 0.05  # mean spacings between interior points and ∂D
_CLUMPS = 12
SETS3D = ("random", "clustered")


def _fill(domain, n: int, draw, gap: float) -> np.ndarray:
    out, have = [], 0
    for _ in range(1000):
        if have >= n:
            break
        c = draw(max(64, 2 * (n - have)))
        c = c[domain.distance(c) > gap]
        out.append(c[: n - have])
        have += len(out[-1])
    if have < n:
        raise ValueError(f"particle_set3d: could not place {n} points in the domain")
    return np.vstack(out)


def particle_set3d(kind: str, domain, n: int, seed: int = 0) -> np.ndarray:
    """``n`` interior points of the set ``kind`` (module docstring) in ``domain``.

    Examples
    --------
    >>> from sphpetsc.geometry.solids import Box
    >>> particle_set3d("clustered", Box(), 500, seed=1).shape
    (500, 3)
    """
    if kind not in SETS3D:
        raise ValueError(f"kind must be one of {list(SETS3D)}, got {kind!r}")
    rng = np.random.default_rng(seed)
    lo, hi = np.array(domain.bounds[:3]), np.array(domain.bounds[3:])
    size = hi - lo
    gap = GAP * float((domain.volume / n) ** (1 / 3))

    def uniform(m):
        return lo + size * rng.random((m, 3))

    if kind == "random":
        return _fill(domain, n, uniform, gap)
    centres = _fill(domain, _CLUMPS, uniform, 0.0)
    sigma = rng.uniform(0.02, 0.08, _CLUMPS) * float(size.max())
    n_back = n // 3

    def clumps(m):
        which = rng.integers(0, _CLUMPS, m)
        return centres[which] + rng.normal(size=(m, 3)) * sigma[which, None]

    return np.vstack([_fill(domain, n_back, uniform, gap),
                      _fill(domain, n - n_back, clumps, gap)])
