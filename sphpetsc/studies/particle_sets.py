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
compared with (docs/results/particle_sets/particle_sets.md).

The property tests draw their sets with a generator they pass in and parameters drawn from
it when omitted (:func:`draw`, kinds :data:`DRAWN_SETS`): :func:`uniform`,
:func:`clustered_mixture` (1-12 clumps of any width, any background share),
:func:`sph_like` (the library's grid moved by up to 0.45 dx), :func:`graded_random`
(density floor + t^g along a random direction) and :func:`lattice` (the library's grid).
Those keep points only 1e-6 mean spacings from ∂D by default and may return a few fewer
than ``n`` (candidates outside D are dropped, never replaced).

One module for the studies, the benchmarks and the tests: ``tests/test_properties.py`` and
``benchmarks/particle_sets.py`` import it from here.
"""

from __future__ import annotations

import numpy as np

from sphpetsc.geometry.protocol import Domain

__all__ = ["CLUMPS", "DRAWN_SETS", "GAP", "PARTICLE_SETS", "SPH_SHIFT", "clustered_mixture",
           "draw", "graded_random", "inside", "lattice", "particle_set", "sph_like", "uniform"]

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
    >>> from sphpetsc.geometry.shapes import UnitSquare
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


# --------------------------------------------------------------------------------------------
# sets drawn from a caller's generator (the property tests' strategies)

#: The sets :func:`draw` makes.
DRAWN_SETS = ("uniform", "clustered", "sph_like", "graded_random", "lattice")


def _gap(domain: Domain, n: int, gap: float | None) -> float:
    return 1e-6 * np.sqrt(domain.area / max(n, 1)) if gap is None else gap


def inside(domain: Domain, pts: np.ndarray, gap: float) -> np.ndarray:
    """The points of ``pts`` (m, 2) inside D and farther than ``gap`` from ∂D."""
    return pts[domain.distance(pts) > gap] if len(pts) else pts


def uniform(domain: Domain, n: int, rng: np.random.Generator,
            gap: float | None = None) -> np.ndarray:
    """At most ``n`` uniform random points of D (rejection from the bounding box)."""
    gap = _gap(domain, n, gap)
    x0, y0, x1, y1 = domain.bounds
    got: list[np.ndarray] = []
    m = 0
    for _ in range(200):
        p = inside(domain, rng.uniform((x0, y0), (x1, y1), (max(4 * n, 64), 2)), gap)
        got.append(p)
        m += len(p)
        if m >= n:
            break
    return np.vstack(got)[:n]


def clustered_mixture(domain: Domain, n: int, rng: np.random.Generator, k: int | None = None,
                      background: float | None = None, width: float | None = None,
                      gap: float | None = None) -> np.ndarray:
    """A mixture of ``k`` Gaussian clumps (1-12 drawn if omitted) of standard deviation
    ``width`` × the domain's diameter (0.01-0.2 drawn), plus a share ``background`` of
    uniform points (0-0.3 drawn); points outside D are dropped."""
    gap = _gap(domain, n, gap)
    x0, y0, x1, y1 = domain.bounds
    diam = float(np.hypot(x1 - x0, y1 - y0))
    k = int(rng.integers(1, 13)) if k is None else k
    background = float(rng.uniform(0.0, 0.3)) if background is None else background
    width = float(rng.uniform(0.01, 0.2)) if width is None else width
    n_bg = round(float(background) * n)
    centres = uniform(domain, k, rng, gap)
    pts = centres[rng.integers(0, len(centres), n - n_bg)] + rng.normal(
        0, width * diam, (n - n_bg, 2))
    pts = inside(domain, pts, gap)
    if n_bg:
        pts = np.vstack([pts, uniform(domain, n_bg, rng, gap)])
    return pts


def lattice(domain: Domain, n: int, rng: np.random.Generator | None = None,
            gap: float | None = None) -> np.ndarray:
    """The library's grid layout of D (its interior particles)."""
    from sphpetsc.particles.layouts import generate

    p = generate(domain, n, "grid")
    return inside(domain, p.points[~p.boundary], _gap(domain, n, gap))


def sph_like(domain: Domain, n: int, rng: np.random.Generator, amp: float | None = None,
             gap: float | None = None) -> np.ndarray:
    """The library's grid, each particle moved in a random direction by a random distance
    up to ``amp`` · dx (``amp`` drawn from 0.05-0.45 if omitted; dx the grid's spacing);
    moved particles that leave D are dropped."""
    gap = _gap(domain, n, gap)
    amp = float(rng.uniform(0.05, 0.45)) if amp is None else amp
    if not 0 <= amp <= 0.45:
        raise ValueError(f"amp must be in [0, 0.45], got {amp}")
    base = lattice(domain, n, gap=gap)
    dx = np.sqrt(domain.area / max(len(base), 1))
    ang = rng.uniform(0, 2 * np.pi, len(base))
    r = amp * dx * np.sqrt(rng.uniform(0, 1, len(base)))  # uniform in the disk of radius amp·dx
    return inside(domain, base + np.column_stack([r * np.cos(ang), r * np.sin(ang)]), gap)


def graded_random(domain: Domain, n: int, rng: np.random.Generator, g: float | None = None,
                  floor: float = 0.02, gap: float | None = None) -> np.ndarray:
    """Random points whose density grows like ``floor`` + t^g along a random direction (t
    from 0 to 1 across D; g drawn from 0.5-3 if omitted), by rejection from uniform ones:
    the spacing changes by up to (1 + floor) / floor."""
    gap = _gap(domain, n, gap)
    g = float(rng.uniform(0.5, 3.0)) if g is None else g
    e = rng.normal(size=2)
    e /= np.linalg.norm(e)
    x0, y0, x1, y1 = domain.bounds
    corners = np.array([[x0, y0], [x1, y0], [x0, y1], [x1, y1]]) @ e
    lo, span = corners.min(), np.ptp(corners) or 1.0
    got: list[np.ndarray] = []
    m = 0
    for _ in range(400):
        cand = uniform(domain, max(4 * n, 64), rng, gap)
        t = np.clip((cand @ e - lo) / span, 0.0, 1.0)
        keep = cand[rng.uniform(0, 1 + floor, len(cand)) < floor + t**g]
        got.append(keep)
        m += len(keep)
        if m >= n:
            break
    return np.vstack(got)[:n]


def draw(kind: str, domain: Domain, n: int, seed: int = 0, **kw) -> np.ndarray:
    """The set ``kind`` (one of :data:`DRAWN_SETS`) of about ``n`` interior points of
    ``domain``, from ``numpy.random.default_rng(seed)``: the same call gives the same points.

    Examples
    --------
    >>> from sphpetsc.geometry.shapes import UnitSquare
    >>> pts = draw("sph_like", UnitSquare(), 400, seed=3, amp=0.3)
    >>> 350 < len(pts) <= 400 and bool(((pts > 0) & (pts < 1)).all())
    True
    """
    makers = {"uniform": uniform, "clustered": clustered_mixture, "sph_like": sph_like,
              "graded_random": graded_random, "lattice": lattice}
    if kind not in makers:
        raise ValueError(f"kind must be one of {list(DRAWN_SETS)}, got {kind!r}")
    return makers[kind](domain, n, np.random.default_rng(seed), **kw)
