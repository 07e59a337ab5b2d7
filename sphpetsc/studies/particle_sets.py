"""Particle sets of the kinds users bring, for studies, benchmarks and property tests.

Every generator returns interior points (n, 2) strictly inside a domain, at least
``GAP`` mean spacings from ∂D (the boundary particles are the library's own, added by
:func:`sphpetsc.from_arrays`), made by rejection from the domain's bounding box with a
seeded ``numpy`` generator, so a set is the same on every machine and rank count:

``random``
    Uniform random points: clumps and voids of every size (the hard case).
``clustered``
    A mixture of Gaussians (``CLUMPS`` clumps of standard deviation 2–8 % of the domain's
    size) over a uniform background of a third of the points: an SPH snapshot after a
    splash.
``sph``
    A lattice of the mean spacing dx, each point moved by up to ``SPH_SHIFT``·dx in each
    coordinate: particles of an SPH code after some steps.
``graded``
    Uniform random s in the bounding box mapped by x = x0 + L·(0.2 s + 0.8 s²) per
    coordinate: the density falls ninefold from one corner to the other.

``halton`` (the library's own layout, :func:`sphpetsc.generate`) is the reference they are
compared with (docs/particle_sets.md).
"""

from __future__ import annotations

import numpy as np

from sphpetsc.geometry.domain import Domain

__all__ = ["CLUMPS", "GAP", "PARTICLE_SETS", "SPH_SHIFT", "particle_set"]

#: Interior points keep this many mean spacings from ∂D (a user's points do not sit on it).
GAP = 0.05
#: Clumps of the ``clustered`` set.
CLUMPS = 12
#: Largest displacement of the ``sph`` set, in mean spacings.
SPH_SHIFT = 0.45
#: The sets :func:`particle_set` makes.
PARTICLE_SETS = ("random", "clustered", "sph", "graded")


def _box(domain: Domain) -> tuple[np.ndarray, np.ndarray]:
    x0, y0, x1, y1 = domain.bounds
    return np.array([x0, y0], dtype=float), np.array([x1 - x0, y1 - y0], dtype=float)


def _keep(domain: Domain, pts: np.ndarray, gap: float) -> np.ndarray:
    return pts[domain.distance(pts) > gap]


def _fill(domain: Domain, n: int, draw, gap: float) -> np.ndarray:
    """``n`` points from ``draw(m)`` (candidates) that lie inside D, farther than ``gap``
    from ∂D, in the order drawn."""
    out: list[np.ndarray] = []
    have = 0
    m = max(64, n)
    for _ in range(200):
        got = _keep(domain, draw(m), gap)
        out.append(got)
        have += len(got)
        if have >= n:
            return np.vstack(out)[:n]
        rate = max(have / max(m * len(out), 1), 1e-3)
        m = int(1.2 * (n - have) / rate) + 64
    raise ValueError(f"particle_set: could not place {n} points in the domain (its area "
                     "may be tiny compared with its bounding box)")


def particle_set(kind: str, domain: Domain, n: int, seed: int = 0) -> np.ndarray:
    """``n`` interior points of the set ``kind`` (module docstring) inside ``domain``.

    Parameters
    ----------
    kind : str
        One of :data:`PARTICLE_SETS`.
    domain : Domain
    n : int
        Interior points wanted (exactly this many).
    seed : int
        Seed of the ``numpy`` generator.

    Returns
    -------
    ndarray, shape (n, 2)

    Examples
    --------
    >>> from sphpetsc.geometry.domain import UnitSquare
    >>> pts = particle_set("clustered", UnitSquare(), 500, seed=1)
    >>> pts.shape, bool((pts > 0).all() and (pts < 1).all())
    ((500, 2), True)
    """
    if kind not in PARTICLE_SETS:
        raise ValueError(f"particle set must be one of {list(PARTICLE_SETS)}, got {kind!r}")
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"particle set: n must be a positive integer, got {n!r}")
    rng = np.random.default_rng(seed)
    lo, size = _box(domain)
    dx = float(np.sqrt(domain.area / n))
    gap = GAP * dx

    def uniform(m):
        return lo + size * rng.random((m, 2))

    if kind == "random":
        return _fill(domain, n, uniform, gap)
    if kind == "graded":
        return _fill(domain, n, lambda m: lo + size * (0.2 * (s := rng.random((m, 2)))
                                                      + 0.8 * s**2), gap)
    if kind == "clustered":
        centres = _fill(domain, CLUMPS, uniform, 0.0)
        sigma = rng.uniform(0.02, 0.08, CLUMPS) * float(size.max())
        n_back = n // 3

        def clumps(m):
            which = rng.integers(0, CLUMPS, m)
            return centres[which] + rng.normal(size=(m, 2)) * sigma[which, None]

        back = _fill(domain, n_back, uniform, gap)
        return np.vstack([back, _fill(domain, n - n_back, clumps, gap)])
    # sph: a lattice of spacing dx over the box, shifted, kept inside; the lattice is made
    # a little finer until it holds n points, then n of them are kept at random
    step = dx
    for _ in range(50):
        nx, ny = (int(np.ceil(size[0] / step)), int(np.ceil(size[1] / step)))
        g = np.stack(np.meshgrid((np.arange(nx) + 0.5) * step, (np.arange(ny) + 0.5) * step),
                     -1).reshape(-1, 2) + lo
        g = g + rng.uniform(-SPH_SHIFT, SPH_SHIFT, g.shape) * step
        g = _keep(domain, g, gap)
        if len(g) >= n:
            return g[np.sort(rng.choice(len(g), n, replace=False))]
        step *= 0.98
    raise ValueError(f"particle_set: could not place {n} SPH-like points in the domain")
