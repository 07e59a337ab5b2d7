"""Layouts that fill a 2D domain with particles: grid, jitter, Halton, and graded Halton.

METHOD.md leaves the placement open; these are ours:

``grid``
    An nx × ny lattice strictly inside the rectangle, nx·ny as close to the requested count
    as the aspect ratio allows; boundary particles at the lattice nodes on ∂D.
``jitter``
    The same lattice, each interior particle moved by a uniform random offset of at most
    a quarter of the lattice step in x and in y (seeded).
``halton``
    A scrambled Halton sequence (seeded) mapped into the box; exactly the requested count.
    Boundary particles are spaced about sqrt(|D|/N) apart.

The count given is the number of *interior* particles. Global particle ids: interior
particles 0 … N−1 in generation order, boundary particles N … N+N_b−1. Generation is
deterministic for a seed and independent of how it is split, so any part ``(rank, size)``
can be generated on its own (see :func:`generate`). A 3D domain (``dim == 3``) is
handed to the layouts of :mod:`.layouts3d`, and its particles tagged here as in 2D.
"""

from __future__ import annotations

import numpy as np

from sphpetsc.geometry.protocol import Domain
from sphpetsc.geometry.shapes import Rectangle
from sphpetsc.particles import layouts3d
from sphpetsc.particles.container import Particles
from sphpetsc.particles.tagging import tag_arrays
from sphpetsc.particles.validation import check_domain

__all__ = ["GRADED_GAP", "LAYOUTS", "MIN_GAP", "block_range", "boundary_share", "generate",
           "grid_shape", "halton_engine"]

LAYOUTS = ("grid", "jitter", "halton")
_JITTER = 0.25  # fraction of the lattice step
_BLOCK = 1 << 16  # jitter random numbers are drawn per block of ids: split-independent


def grid_shape(domain: Rectangle, n: int) -> tuple[int, int]:
    """The lattice nx × ny used for ``n`` interior particles on a rectangle."""
    nx = max(1, round(np.sqrt(n * domain.width / domain.height)))
    ny = max(1, round(n / nx))
    return nx, ny


def block_range(total: int, part: tuple[int, int]) -> tuple[int, int]:
    """The ``part = (rank, size)``-th of ``size`` contiguous blocks [a, b) of ``total``
    items (the blocks of ids that each rank makes or reads)."""
    rank, size = part
    return total * rank // size, total * (rank + 1) // size


def _check_count(n) -> int:
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n <= 0:
        raise ValueError(f"particles (interior count) must be a positive integer, got {n!r}")
    return int(n)


def _check_part(part) -> tuple[int, int]:
    if (not isinstance(part, tuple) or len(part) != 2
            or not all(isinstance(v, (int, np.integer)) and not isinstance(v, bool) for v in part)
            or not 0 <= part[0] < part[1]):
        raise ValueError(f"part must be (rank, size) with 0 ≤ rank < size, got {part!r}")
    return int(part[0]), int(part[1])


def generate(
    domain: Domain,
    n: int,
    layout: str = "halton",
    seed: int = 0,
    part: tuple[int, int] = (0, 1),
    density=None,
) -> Particles:
    """Make ``n`` interior particles in ``domain`` and boundary particles along ∂D.

    Parameters
    ----------
    domain : Domain
        Any domain. On a :class:`~sphpetsc.geometry.shapes.Rectangle` the layouts are the original
        ones (grid and jitter round ``n`` to a full nx × ny lattice). On any other domain
        every layout makes exactly ``n`` interior particles, all farther than
        ``MIN_GAP · dx`` from ∂D (see Notes).
    n : int
        Requested number of interior particles (unknowns); the returned ``n_interior`` is
        the count made.
    layout : {'grid', 'jitter', 'halton'}
    seed : int
        Seed of the jitter and of the Halton scrambling.
    part : (rank, size)
        Make only the ``rank``-th of ``size`` contiguous blocks of ids (interior and
        boundary separately). The union over ranks equals the ``(0, 1)`` result.
    density : callable, optional
        Graded particles (``halton`` only): ``density(points (m, 2)) → (m,)`` values in
        (0, 1], the acceptance probability of a candidate, so the particle density is
        proportional to it. Exactly ``n`` interior particles, independent of the split;
        boundary particles follow the same density along ∂D (spacing ∝ density^(-1/2)).
        ``spacing`` is still the mean sqrt(|D|/n): use ``Scheme(smoothing="local")``.

    Returns
    -------
    Particles

    Notes
    -----
    Other domains, ``halton``: the scrambled Halton sequence of the bounding box, keeping
    the points inside D (rejection) in sequence order until there are ``n``. A rank's
    block [a, b) is known only after the inside test of every box point before it, so
    rank r tests about (r + 1)/size · n · |box|/|D| points and keeps only its block
    (memory O(n/size), time O(n) on the last rank).
    ``grid`` / ``jitter``: a square lattice of step s over the box (jittered by ±s/4 per
    lattice index), s tuned until at least ``n`` lattice points lie inside; the surplus
    nearest to ∂D is dropped. Every rank evaluates the whole lattice (time O(n)) and
    keeps its block. Boundary particles: :meth:`Domain.boundary_points` at spacing
    dx, each rank making only its block (:func:`boundary_share`).
    """
    n = _check_count(n)
    if layout not in LAYOUTS:
        raise ValueError(f"layout must be one of {list(LAYOUTS)}, got {layout!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    part = _check_part(part)
    if getattr(domain, "dim", 2) == 3:  # the 3D layouts, tagged as the 2D ones are
        if density is not None:
            raise ValueError("density (graded particles) is 2D only")
        check_domain(domain)
        p = layouts3d.generate(domain, n, layout, seed, part)
        tags, corner, normals, names = tag_arrays(domain, p.points, p.boundary)
        return Particles(p.points, p.boundary, p.ids, p.spacing, p.n_interior, p.n_boundary,
                         p.layout, domain, tags=tags, corner_tags=corner, normals=normals,
                         tag_names=names)
    if density is not None:
        if layout != "halton":
            raise ValueError(f"density (graded particles) needs layout 'halton', got "
                             f"{layout!r}")
        if not callable(density):
            raise ValueError(f"density must be a function of points (m, 2) → (m,) values "
                             f"in (0, 1], got {type(density).__name__}")
        check_domain(domain)
        return _generate_graded(domain, n, seed, part, density)
    if not isinstance(domain, Rectangle):
        check_domain(domain)
        return _generate_general(domain, n, layout, seed, part)
    if layout in ("grid", "jitter"):
        nx, ny = grid_shape(domain, n)
        dx, dy = domain.width / (nx + 1), domain.height / (ny + 1)
        n_int = nx * ny
        a, b = block_range(n_int, part)
        k = np.arange(a, b, dtype=np.int64)
        pts = np.column_stack(
            [domain.x0 + (k % nx + 1) * dx, domain.y0 + (k // nx + 1) * dy]
        )
        if layout == "jitter":
            pts += _jitter(seed, a, b) * np.array([dx, dy])
        nb = 2 * (nx + ny + 2)
        ba, bb = block_range(nb, part)
        bnd = (domain.boundary_points_counts(nx + 1, ny + 1, ba, bb), nb, ba)
        spacing = float(np.sqrt(dx * dy))
    else:
        n_int = n
        a, b = block_range(n_int, part)
        engine = halton_engine(seed)
        if a:
            _skip(engine, a)
        unit = engine.random(b - a)
        x0, y0, x1, y1 = domain.bounds
        pts = np.column_stack([x0 + (x1 - x0) * unit[:, 0], y0 + (y1 - y0) * unit[:, 1]])
        spacing = float(np.sqrt(domain.area / n_int))
        bnd = boundary_share(domain, spacing, part)
    return _assemble(domain, pts, a, b, n_int, bnd, part, spacing, layout)


def boundary_share(domain: Domain, spacing: float, part: tuple[int, int] = (0, 1)
                   ) -> tuple[np.ndarray, int, int]:
    """The ``part = (rank, size)``-th contiguous block of ``domain.boundary_points(spacing)``.

    Returns ``(points, total, first)``: the block, the number of boundary points in all and
    the global index of the block's first. Built-in domains make only the block
    (``boundary_count`` / ``boundary_block``); another :class:`Domain` is sliced from the
    whole set.
    """
    if hasattr(domain, "boundary_block") and hasattr(domain, "boundary_count"):
        nb = int(domain.boundary_count(spacing))
        ba, bb = block_range(nb, part)
        return np.asarray(domain.boundary_block(spacing, ba, bb), dtype=float), nb, ba
    d = int(getattr(domain, "dim", 2))
    bnd_all = np.asarray(domain.boundary_points(spacing), dtype=float).reshape(-1, d)
    ba, bb = block_range(len(bnd_all), part)
    return bnd_all[ba:bb], len(bnd_all), ba


def _assemble(domain, pts, a, b, n_int, bnd, part, spacing, layout) -> Particles:
    block, nb, ba = bnd
    bb = ba + len(block)
    points = np.vstack([pts, block])
    boundary = np.zeros(len(points), dtype=bool)
    boundary[len(pts):] = True
    ids = np.concatenate([np.arange(a, b), n_int + np.arange(ba, bb)]).astype(np.int64)
    tags, corner, normals, names = tag_arrays(domain, points, boundary)
    return Particles(points, boundary, ids, spacing, n_int, nb, layout, domain, tags=tags,
                     corner_tags=corner, normals=normals, tag_names=names)


def _skip(engine, a: int) -> None:
    """Start a Halton engine at point ``a`` by its index (``num_generated``): the same
    points as scipy's ``fast_forward``, which draws the ``a`` points before and costs the
    last rank O(N) (docs/results/weak_scaling/weak_scaling.md, item 7)."""
    if isinstance(getattr(engine, "num_generated", None), int):
        engine.num_generated = a
    else:  # pragma: no cover - another scipy's engine
        engine.fast_forward(a)


def halton_engine(seed: int, d: int = 2):
    """The scrambled Halton engine in ``d`` dimensions, seeded by ``seed``: scipy 1.10's
    ``qmc.Halton(d, scramble=True, seed=default_rng(seed))`` point for point
    (:class:`~sphpetsc.particles.halton.ScrambledHalton`, without importing scipy.stats)."""
    from sphpetsc.particles.halton import ScrambledHalton

    return ScrambledHalton(d, np.random.default_rng(seed))


#: Interior particles made by :func:`generate` in a non-rectangular domain keep more than
#: this fraction of the spacing dx from ∂D. Zero: particles at any ε·dx from ∂D left δ,
#: the iterations and cond(A) unchanged (benchmarks/near_boundary.py,
#: docs/results/boundary/boundary.md).
MIN_GAP = 0.0


def _generate_general(domain: Domain, n: int, layout: str, seed: int,
                      part: tuple[int, int]) -> Particles:
    area = float(domain.area)
    spacing = float(np.sqrt(area / n))
    x0, y0, x1, y1 = domain.bounds
    gap = MIN_GAP * spacing
    a, b = block_range(n, part)
    if layout == "halton":
        engine = halton_engine(seed)
        box = (x1 - x0) * (y1 - y0)
        chunk = max(1024, int(1.1 * b * box / area) + 256)
        mine, seen = [], 0
        while seen < b:
            unit = engine.random(chunk)
            cand = np.column_stack([x0 + (x1 - x0) * unit[:, 0], y0 + (y1 - y0) * unit[:, 1]])
            cand = cand[domain.distance(cand) > gap]
            lo, hi = max(a - seen, 0), min(b - seen, len(cand))
            if hi > lo:
                mine.append(cand[lo:hi])
            seen += len(cand)
            chunk = max(1024, int(1.1 * (b - seen) * box / area) + 256)
        pts = np.vstack(mine) if mine else np.empty((0, 2))
    else:
        pts_all, spacing = _lattice_in(domain, n, layout, seed, gap)
        pts = pts_all[a:b]
    return _assemble(domain, pts, a, b, n, boundary_share(domain, spacing, part), part,
                     spacing, layout)


def _density_values(density, pts: np.ndarray) -> np.ndarray:
    vals = np.asarray(density(pts), dtype=float)
    if vals.shape != (len(pts),):
        raise ValueError(f"density must return one value per point, shape ({len(pts)},), got "
                         f"shape {vals.shape}")
    bad = ~((vals > 0) & (vals <= 1))
    if np.any(bad):
        p = pts[np.flatnonzero(bad)[0]]
        where = ", ".join(f"{v:.6g}" for v in p)
        raise ValueError(f"density must lie in (0, 1] (an acceptance probability), got "
                         f"{vals[bad][0]!r} at ({where}); divide it by its maximum")
    return vals


#: Graded interior particles keep more than this fraction of their own spacing
#: (spacing·sqrt(mean density/density)) from ∂D: a nested Halton point very near the L
#: shape's re-entrant corner stays in every larger set and holds δ still without it
#: (docs/results/graded/graded.md).
GRADED_GAP = 0.25


def _generate_graded(domain: Domain, n: int, seed: int, part: tuple[int, int],
                     density) -> Particles:
    """Halton points in the box (3 dimensions: x, y and the acceptance draw t), kept when
    inside D and t < density(x, y), in sequence order until there are n."""
    area = float(domain.area)
    spacing = float(np.sqrt(area / n))
    x0, y0, x1, y1 = domain.bounds
    box = (x1 - x0) * (y1 - y0)
    a, b = block_range(n, part)
    engine = halton_engine(seed, d=3)
    # mean acceptance over D, from a fixed probe set (the same on every rank)
    probe = halton_engine(seed + 1).random(4096)
    probe = np.column_stack([x0 + (x1 - x0) * probe[:, 0], y0 + (y1 - y0) * probe[:, 1]])
    probe = probe[domain.distance(probe) > 0]
    mean_acc = float(_density_values(density, probe).mean()) if len(probe) else 1.0
    rate = mean_acc * area / box
    chunk = max(1024, int(1.1 * b / rate) + 256)
    mine, seen = [], 0
    while seen < b:
        unit = engine.random(chunk)
        cand = np.column_stack([x0 + (x1 - x0) * unit[:, 0], y0 + (y1 - y0) * unit[:, 1]])
        dist = domain.distance(cand)
        inside = dist > 0
        keep = np.zeros(len(cand), dtype=bool)
        rho = _density_values(density, cand[inside])
        # not nearer to ∂D than GRADED_GAP × the point's own spacing (GRADED_GAP's note)
        keep[inside] = (unit[inside, 2] < rho) & (
            dist[inside] > GRADED_GAP * spacing * np.sqrt(mean_acc / rho))
        cand = cand[keep]
        lo, hi = max(a - seen, 0), min(b - seen, len(cand))
        if hi > lo:
            mine.append(cand[lo:hi])
        seen += len(cand)
        chunk = max(1024, int(1.1 * (b - seen) / rate) + 256)
    pts = np.vstack(mine) if mine else np.empty((0, 2))
    # the graded boundary is thinned in one sequential pass along ∂D (O(√n · grading)
    # points), so every rank makes it whole and keeps its block
    bnd_all = _graded_boundary(domain, spacing, density, mean_acc)
    ba, bb = block_range(len(bnd_all), part)
    return _assemble(domain, pts, a, b, n, (bnd_all[ba:bb], len(bnd_all), ba), part, spacing,
                     "halton")


def _graded_boundary(domain: Domain, spacing: float, density, mean_acc: float) -> np.ndarray:
    """Boundary particles at the local spacing spacing·sqrt(mean/density(x)): a fine set
    along ∂D (corners kept) thinned by arc length, every turn of the fine set kept."""
    coarse = domain.boundary_points(spacing / 4)
    top = float(_density_values(density, coarse).max())
    fine_step = spacing * np.sqrt(mean_acc / top) / 4
    fine = domain.boundary_points(min(fine_step, spacing / 4))
    target = spacing * np.sqrt(mean_acc / _density_values(density, fine))
    step = np.hypot(*(np.roll(fine, -1, axis=0) - fine).T)
    # a corner (or a loop's end): the direction turns by more than 10° there
    e_in = fine - np.roll(fine, 1, axis=0)
    e_out = np.roll(fine, -1, axis=0) - fine
    cosang = (e_in * e_out).sum(axis=1) / np.maximum(
        np.hypot(*e_in.T) * np.hypot(*e_out.T), 1e-300)
    corner = cosang < np.cos(np.radians(10.0))
    keep = np.zeros(len(fine), dtype=bool)
    acc = np.inf
    for i in range(len(fine)):  # O(√n · grading) points: a plain loop is fine
        if corner[i] or acc >= 1.0 - 1e-9:
            keep[i] = True
            acc = 0.0
        acc += step[i] / target[i]
    return fine[keep]


def _lattice_in(domain: Domain, n: int, layout: str, seed: int, gap_frac_dx: float):
    """Exactly n (jittered) lattice points in D, in lattice order, and the lattice step."""
    x0, y0, x1, y1 = domain.bounds
    s = float(np.sqrt(domain.area / n))
    gap = gap_frac_dx

    def lattice(step: float):
        nx, ny = int(np.ceil((x1 - x0) / step)), int(np.ceil((y1 - y0) / step))
        k = np.arange(nx * ny, dtype=np.int64)
        p = np.column_stack([x0 + (k % nx + 0.5) * step, y0 + (k // nx + 0.5) * step])
        if layout == "jitter":
            p += _jitter(seed, 0, nx * ny) * step
        d = domain.distance(p)
        keep = d > gap * step / s
        return p[keep], d[keep]

    for _ in range(60):
        p, d = lattice(s)
        c = len(p)
        # accept a surplus of at most about one layer along ∂D (it is trimmed below)
        if n <= c <= n + max(4.0, 0.5 * domain.perimeter / s):
            break
        s *= np.sqrt(c / n) if c > n else min(np.sqrt(c / n), 0.999) if c else 0.5
    else:
        raise RuntimeError(f"could not fit a lattice of {n} points into {domain!r}")
    if c > n:  # drop the surplus nearest to ∂D (stable: ties keep lattice order)
        drop = np.argsort(d, kind="stable")[: c - n]
        keep = np.ones(c, dtype=bool)
        keep[drop] = False
        p = p[keep]
    return p, float(s)


def _jitter(seed: int, a: int, b: int) -> np.ndarray:
    """Offsets in [−1/4, 1/4]² for ids a … b−1, drawn per fixed block of ids."""
    out = np.empty((b - a, 2))
    first, last = a // _BLOCK, (b - 1) // _BLOCK if b > a else a // _BLOCK - 1
    for blk in range(first, last + 1):
        rng = np.random.default_rng([seed, blk])
        vals = rng.uniform(-_JITTER, _JITTER, size=(_BLOCK, 2))
        lo, hi = max(a, blk * _BLOCK), min(b, (blk + 1) * _BLOCK)
        out[lo - a : hi - a] = vals[lo - blk * _BLOCK : hi - blk * _BLOCK]
    return out


