"""Particle sets that users bring, for the property tests and the benchmarks (issue 17).

Every generator takes a :mod:`sphpetsc.geometry.domain` object, a count ``n`` and a numpy
``Generator`` and returns interior points of D, all farther than ``gap`` from ∂D (default
1e-6 of the mean spacing). The count returned may be a little below ``n`` where points fall
outside D and are dropped (never above it).

* :func:`uniform` — uniform random points (rejection from the bounding box);
* :func:`clustered` — a mixture of Gaussians (``k`` clumps), with a uniform background;
* :func:`sph_like` — the library's grid, each particle moved by up to ``amp`` · dx (an SPH
  snapshot after some flow);
* :func:`graded_random` — random points whose density grows along a direction like
  t^g (not the library's quasi-random graded layout);
* :func:`lattice` — the library's own grid layout.

Importable as ``import particle_sets`` with ``tests/`` on ``sys.path`` (pytest puts it
there; ``benchmarks/properties_long.py`` does so too)::

    sys.path.insert(0, str(ROOT / "tests"))
    import particle_sets
"""

from __future__ import annotations

import numpy as np

__all__ = ["KINDS", "clustered", "graded_random", "lattice", "make", "sph_like", "uniform"]

#: The generators by name (see :func:`make`).
KINDS = ("uniform", "clustered", "sph_like", "graded_random", "lattice")


def _gap(dom, n: int, gap: float | None) -> float:
    return 1e-6 * np.sqrt(dom.area / max(n, 1)) if gap is None else gap


def _inside(dom, pts: np.ndarray, gap: float) -> np.ndarray:
    return pts[dom.distance(pts) > gap] if len(pts) else pts


def uniform(dom, n: int, rng: np.random.Generator, gap: float | None = None) -> np.ndarray:
    """``n`` uniform random points of D (rejection from the bounding box)."""
    gap = _gap(dom, n, gap)
    x0, y0, x1, y1 = dom.bounds
    got: list[np.ndarray] = []
    m = 0
    for _ in range(200):
        p = _inside(dom, rng.uniform((x0, y0), (x1, y1), (max(4 * n, 64), 2)), gap)
        got.append(p)
        m += len(p)
        if m >= n:
            break
    return np.vstack(got)[:n]


def clustered(dom, n: int, rng: np.random.Generator, k: int | None = None,
              background: float | None = None, width: float | None = None,
              gap: float | None = None) -> np.ndarray:
    """A mixture of ``k`` Gaussian clumps (1-12 drawn if omitted) of standard deviation
    ``width`` × the domain's diameter (0.01-0.2 drawn), plus a share ``background`` of
    uniform points (0-0.3 drawn); points outside D are dropped."""
    gap = _gap(dom, n, gap)
    x0, y0, x1, y1 = dom.bounds
    diam = float(np.hypot(x1 - x0, y1 - y0))
    k = int(rng.integers(1, 13)) if k is None else k
    background = float(rng.uniform(0.0, 0.3)) if background is None else background
    width = float(rng.uniform(0.01, 0.2)) if width is None else width
    n_bg = round(float(background) * n)
    centres = uniform(dom, k, rng, gap)
    pts = centres[rng.integers(0, len(centres), n - n_bg)] + rng.normal(
        0, width * diam, (n - n_bg, 2))
    pts = _inside(dom, pts, gap)
    if n_bg:
        pts = np.vstack([pts, uniform(dom, n_bg, rng, gap)])
    return pts


def lattice(dom, n: int, rng: np.random.Generator | None = None,
            gap: float | None = None) -> np.ndarray:
    """The library's grid layout of D (its interior particles)."""
    from sphpetsc.particles.core import generate

    p = generate(dom, n, "grid")
    return _inside(dom, p.points[~p.boundary], _gap(dom, n, gap))


def sph_like(dom, n: int, rng: np.random.Generator, amp: float | None = None,
             gap: float | None = None) -> np.ndarray:
    """The library's grid, each particle moved in a random direction by a random distance
    up to ``amp`` · dx (``amp`` drawn from 0.05-0.45 if omitted; dx the grid's spacing);
    moved particles that leave D are dropped."""
    gap = _gap(dom, n, gap)
    amp = float(rng.uniform(0.05, 0.45)) if amp is None else amp
    if not 0 <= amp <= 0.45:
        raise ValueError(f"amp must be in [0, 0.45], got {amp}")
    base = lattice(dom, n, gap=gap)
    dx = np.sqrt(dom.area / max(len(base), 1))
    ang = rng.uniform(0, 2 * np.pi, len(base))
    r = amp * dx * np.sqrt(rng.uniform(0, 1, len(base)))  # uniform in the disk of radius amp·dx
    return _inside(dom, base + np.column_stack([r * np.cos(ang), r * np.sin(ang)]), gap)


def graded_random(dom, n: int, rng: np.random.Generator, g: float | None = None,
                  floor: float = 0.02, gap: float | None = None) -> np.ndarray:
    """Random points whose density grows like ``floor`` + t^g along a random direction (t
    from 0 to 1 across D; g drawn from 0.5-3 if omitted), by rejection from uniform ones:
    the spacing changes by up to (1 + floor) / floor."""
    gap = _gap(dom, n, gap)
    g = float(rng.uniform(0.5, 3.0)) if g is None else g
    e = rng.normal(size=2)
    e /= np.linalg.norm(e)
    x0, y0, x1, y1 = dom.bounds
    corners = np.array([[x0, y0], [x1, y0], [x0, y1], [x1, y1]]) @ e
    lo, span = corners.min(), np.ptp(corners) or 1.0
    got: list[np.ndarray] = []
    m = 0
    for _ in range(400):
        cand = uniform(dom, max(4 * n, 64), rng, gap)
        t = np.clip((cand @ e - lo) / span, 0.0, 1.0)
        keep = cand[rng.uniform(0, 1 + floor, len(cand)) < floor + t**g]
        got.append(keep)
        m += len(keep)
        if m >= n:
            break
    return np.vstack(got)[:n]


def make(kind: str, dom, n: int, seed: int = 0, **kw) -> np.ndarray:
    """The set ``kind`` (one of :data:`KINDS`) of about ``n`` interior points of ``dom``,
    from ``numpy.random.default_rng(seed)``: the same call gives the same points."""
    rng = np.random.default_rng(seed)
    if kind == "uniform":
        return uniform(dom, n, rng, **kw)
    if kind == "clustered":
        return clustered(dom, n, rng, **kw)
    if kind == "sph_like":
        return sph_like(dom, n, rng, **kw)
    if kind == "graded_random":
        return graded_random(dom, n, rng, **kw)
    if kind == "lattice":
        return lattice(dom, n, rng, **kw)
    raise ValueError(f"kind must be one of {list(KINDS)}, got {kind!r}")
