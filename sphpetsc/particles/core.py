"""Particles: interior particles (the unknowns) and boundary particles on ∂D.

Layouts (METHOD.md leaves the placement open; these are ours):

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
can be generated on its own (see :func:`generate`).

Every boundary particle carries the tag of its part of ∂D and its outward unit normal
(:func:`sphpetsc.geometry.domain.boundary_info`, which states the corner rule); a user's set may
also flag any of its particles Dirichlet with given values (a free surface).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from sphpetsc.geometry.domain import Domain, Rectangle

__all__ = [
    "LAYOUTS",
    "Particles",
    "find_duplicates",
    "from_arrays",
    "generate",
    "grid_shape",
]

LAYOUTS = ("grid", "jitter", "halton")
_JITTER = 0.25  # fraction of the lattice step
_BLOCK = 1 << 16  # jitter random numbers are drawn per block of ids: split-independent


@dataclass(frozen=True)
class Particles:
    """A set of particles (all of them, or one rank's share).

    Attributes
    ----------
    points : ndarray, shape (n, 2)
    boundary : ndarray of bool, shape (n,)
        True for particles on ∂D (known values g).
    ids : ndarray of int64, shape (n,)
        Global particle ids, stable whatever the number of ranks.
    spacing : float
        Mean interior particle spacing dx; the scheme's h is κ·dx.
    n_interior, n_boundary : int
        Global counts.
    layout : str
        How they were made (``grid``, ``jitter``, ``halton`` or ``user``).
    domain : Domain or None
        The domain D they fill (set by :func:`generate` and :func:`from_arrays`).
    comm : mpi4py communicator or None
        The ranks that share the set (``None``: held whole by one process). Like the mesh
        of DOLFINx, the particles carry it, so no later call takes it again.
    tags : ndarray of int16, shape (n,), or None
        The boundary tag of each boundary particle, an index into ``tag_names``; −1 at
        interior particles. ``None`` only for a set built by hand (see :meth:`with_tags`).
    corner_tags : ndarray of int16, shape (n,), or None
        At a corner between two differently tagged sides, the other side's tag; else −1
        (the corner rule: :func:`sphpetsc.geometry.domain.boundary_info`).
    normals : ndarray, shape (n, d), or None
        Outward unit normals of boundary particles; zero rows at interior particles.
    tag_names : tuple of str
        The domain's tag names (:func:`sphpetsc.geometry.domain.boundary_tags`).
    dirichlet : ndarray of bool, shape (n,), or None
        Particles a user flagged Dirichlet (a free surface), interior or boundary ones;
        ``None``: none flagged.
    dirichlet_values : ndarray, shape (n,), or None
        Their values; NaN where not flagged, or where the problem's g is to be used.
    """

    points: np.ndarray
    boundary: np.ndarray
    ids: np.ndarray
    spacing: float
    n_interior: int
    n_boundary: int
    layout: str = "user"
    domain: Any = field(default=None, repr=False, compare=False)
    comm: Any = field(default=None, repr=False, compare=False)
    tags: np.ndarray | None = field(default=None, repr=False, compare=False)
    corner_tags: np.ndarray | None = field(default=None, repr=False, compare=False)
    normals: np.ndarray | None = field(default=None, repr=False, compare=False)
    tag_names: tuple[str, ...] = field(default=(), compare=False)
    dirichlet: np.ndarray | None = field(default=None, repr=False, compare=False)
    dirichlet_values: np.ndarray | None = field(default=None, repr=False, compare=False)

    def __len__(self) -> int:
        return len(self.ids)

    @property
    def dim(self) -> int:
        """The dimension d of the points."""
        return int(self.points.shape[1]) if self.points.ndim == 2 else 2

    @property
    def interior(self) -> np.ndarray:
        """Points of the interior particles held here."""
        return self.points[~self.boundary]

    @property
    def boundary_tag_ids(self) -> np.ndarray:
        """Tag ids of the boundary particles held here, in their order (int16, (m,))."""
        return self._tagged().tags[self.boundary]

    @property
    def boundary_normals(self) -> np.ndarray:
        """Outward unit normals of the boundary particles held here ((m, d))."""
        return self._tagged().normals[self.boundary]

    def _tagged(self) -> Particles:
        if self.tags is None:
            raise ValueError("these particles carry no boundary tags (built by hand); call "
                             "with_tags() first")
        return self

    def tag_id(self, name: str) -> int:
        """The id of tag ``name`` (one line naming the domain's tags if it has none)."""
        if name in self.tag_names:
            return self.tag_names.index(name)
        raise ValueError(f"unknown boundary tag {name!r}; this domain's tags are "
                         f"{', '.join(('all', *self.tag_names))}")

    def tag_mask(self, name: str) -> np.ndarray:
        """True at the boundary particles held here whose tag is ``name`` (``all``: every
        boundary particle)."""
        from sphpetsc.geometry.domain import ALL

        if name == ALL:
            return self.boundary.copy()
        return self.boundary & (self._tagged().tags == self.tag_id(name))

    def with_tags(self) -> Particles:
        """These particles with tags and normals from their domain (itself if they have
        them)."""
        if self.tags is not None:
            return self
        if self.domain is None:
            raise ValueError("particles without a domain cannot be tagged")
        tags, corner, normals, names = _tag_arrays(self.domain, self.points, self.boundary,
                                                   self.spacing)
        return replace(self, tags=tags, corner_tags=corner, normals=normals, tag_names=names)

    def take(self, index: np.ndarray) -> Particles:
        """The subset ``index`` (a mask or indices), with the same global metadata."""
        opt = {name: None if getattr(self, name) is None else getattr(self, name)[index]
               for name in _PER_PARTICLE}
        return replace(
            self, points=self.points[index], boundary=self.boundary[index], ids=self.ids[index],
            **opt)


#: The optional per-particle arrays of :class:`Particles` (carried by take and partition).
_PER_PARTICLE = ("tags", "corner_tags", "normals", "dirichlet", "dirichlet_values")


def can_tag(domain) -> bool:
    """Whether boundary particles in ``domain`` can be given tags and normals: it has
    ``boundary_info``, or a ``boundary_sample`` to look them up in, or one tag only."""
    from sphpetsc.geometry.domain import boundary_tags

    return (callable(getattr(domain, "boundary_info", None))
            or callable(getattr(domain, "boundary_sample", None))
            or len(boundary_tags(domain)) == 1)


def _sample_info(domain, points: np.ndarray, spacing: float | None):
    """Tags and normals of boundary particles looked up in the domain's own
    ``boundary_sample(spacing)`` (the 3D solids' form: points, normals, tag → indices)."""
    from sphpetsc.geometry.domain import BoundaryInfo, boundary_tags

    if spacing is None:
        raise ValueError(f"tagging boundary particles of a {type(domain).__name__} needs "
                         "their spacing")
    sample = domain.boundary_sample(spacing)
    sp = np.asarray(sample.points, dtype=float)
    ids = np.full(len(sp), -1, dtype=np.int16)
    for k, name in enumerate(boundary_tags(domain)):
        ids[np.asarray(sample.tags.get(name, []), dtype=np.int64)] = k
    dist, near = cKDTree(sp).query(points) if len(sp) else (np.full(len(points), np.inf),
                                                             np.zeros(len(points), int))
    bad = dist > 1e-9 * spacing
    if np.any(bad):
        p = points[np.flatnonzero(bad)[0]]
        raise ValueError(f"{int(bad.sum())} boundary particle(s) are not points of the "
                         f"domain's boundary sample (first: ({', '.join(f'{v:.6g}' for v in p)}"
                         f")), so they cannot be tagged")
    return BoundaryInfo(ids[near], np.full(len(points), -1, dtype=np.int16),
                        np.asarray(sample.normals, dtype=float)[near])


def _tag_arrays(domain, points: np.ndarray, boundary: np.ndarray,
                spacing: float | None = None):
    """Per-particle tags, corner tags and normals (−1 / −1 / 0 at interior particles) and
    the tag names, from the domain's :func:`~sphpetsc.geometry.domain.boundary_info` (or, for a
    domain that only has ``boundary_sample``, from that sample at ``spacing``)."""
    from sphpetsc.geometry.domain import boundary_info, boundary_tags

    n, d = points.shape
    tags = np.full(n, -1, dtype=np.int16)
    corner = np.full(n, -1, dtype=np.int16)
    normals = np.zeros((n, d))
    if boundary.any():
        if (not callable(getattr(domain, "boundary_info", None))
                and callable(getattr(domain, "boundary_sample", None))
                and spacing is not None):
            info = _sample_info(domain, points[boundary], spacing)
        else:
            info = boundary_info(domain, points[boundary])
        tags[boundary] = info.tags
        corner[boundary] = info.corner_tags
        normals[boundary] = info.normals
    return tags, corner, normals, boundary_tags(domain)


def grid_shape(domain: Rectangle, n: int) -> tuple[int, int]:
    """The lattice nx × ny used for ``n`` interior particles on a rectangle."""
    nx = max(1, round(np.sqrt(n * domain.width / domain.height)))
    ny = max(1, round(n / nx))
    return nx, ny


def _split(total: int, part: tuple[int, int]) -> tuple[int, int]:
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


def _check_domain(domain) -> None:
    if not isinstance(domain, Domain):
        raise ValueError(
            f"domain must be a Domain (Rectangle, Disk, Annulus, Polygon, …), got "
            f"{type(domain).__name__}"
        )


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
        Any domain. On a :class:`~sphpetsc.geometry.domain.Rectangle` the layouts are the original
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
    if density is not None:
        if layout != "halton":
            raise ValueError(f"density (graded particles) needs layout 'halton', got "
                             f"{layout!r}")
        if not callable(density):
            raise ValueError(f"density must be a function of points (m, 2) → (m,) values "
                             f"in (0, 1], got {type(density).__name__}")
        _check_domain(domain)
        return _generate_graded(domain, n, seed, part, density)
    if not isinstance(domain, Rectangle):
        _check_domain(domain)
        return _generate_general(domain, n, layout, seed, part)
    if layout in ("grid", "jitter"):
        nx, ny = grid_shape(domain, n)
        dx, dy = domain.width / (nx + 1), domain.height / (ny + 1)
        n_int = nx * ny
        a, b = _split(n_int, part)
        k = np.arange(a, b, dtype=np.int64)
        pts = np.column_stack(
            [domain.x0 + (k % nx + 1) * dx, domain.y0 + (k // nx + 1) * dy]
        )
        if layout == "jitter":
            pts += _jitter(seed, a, b) * np.array([dx, dy])
        nb = 2 * (nx + ny + 2)
        ba, bb = _split(nb, part)
        bnd = (domain.boundary_points_counts(nx + 1, ny + 1, ba, bb), nb, ba)
        spacing = float(np.sqrt(dx * dy))
    else:
        n_int = n
        a, b = _split(n_int, part)
        engine = _halton_engine(seed)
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
        ba, bb = _split(nb, part)
        return np.asarray(domain.boundary_block(spacing, ba, bb), dtype=float), nb, ba
    bnd_all = np.asarray(domain.boundary_points(spacing), dtype=float).reshape(-1, 2)
    ba, bb = _split(len(bnd_all), part)
    return bnd_all[ba:bb], len(bnd_all), ba


def _assemble(domain, pts, a, b, n_int, bnd, part, spacing, layout) -> Particles:
    block, nb, ba = bnd
    bb = ba + len(block)
    points = np.vstack([pts, block])
    boundary = np.zeros(len(points), dtype=bool)
    boundary[len(pts):] = True
    ids = np.concatenate([np.arange(a, b), n_int + np.arange(ba, bb)]).astype(np.int64)
    tags, corner, normals, names = _tag_arrays(domain, points, boundary)
    return Particles(points, boundary, ids, spacing, n_int, nb, layout, domain, tags=tags,
                     corner_tags=corner, normals=normals, tag_names=names)


def _skip(engine, a: int) -> None:
    """Start a Halton engine at point ``a``. scipy's ``fast_forward`` draws and drops the a
    points before, O(N) time and memory on the last rank (1.7 µs per particle per rank
    at 8 ranks, docs/weak_scaling.md); the van der Corput digits only need the start
    index, which scipy's Halton keeps in ``num_generated`` (the same points, bit for bit)."""
    if isinstance(getattr(engine, "num_generated", None), int):
        engine.num_generated = a
    else:  # pragma: no cover - another scipy's engine
        engine.fast_forward(a)


def _halton_engine(seed: int, d: int = 2):
    from scipy.stats import qmc

    try:
        return qmc.Halton(d=d, scramble=True, rng=np.random.default_rng(seed))
    except TypeError:  # scipy < 1.15 names it seed
        return qmc.Halton(d=d, scramble=True, seed=np.random.default_rng(seed))


#: Interior particles made by :func:`generate` in a non-rectangular domain keep more than
#: this fraction of the spacing dx from ∂D. Zero: measured (benchmarks/near_boundary.py,
#: disk, 4,000 Halton particles, scheme lsq) with 40 extra particles at ε·dx from ∂D,
#: ε = 0.3 … 1e-8, δ stayed 3.7e-6, GMRES+BoomerAMG 12–13 iterations and cond₁(A) ≈ 1.8e3
#: for every ε (the shrink rule and the unit row scaling keep such rows well scaled), so
#: no minimum distance is imposed.
MIN_GAP = 0.0


def _generate_general(domain: Domain, n: int, layout: str, seed: int,
                      part: tuple[int, int]) -> Particles:
    area = float(domain.area)
    spacing = float(np.sqrt(area / n))
    x0, y0, x1, y1 = domain.bounds
    gap = MIN_GAP * spacing
    a, b = _split(n, part)
    if layout == "halton":
        engine = _halton_engine(seed)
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
        raise ValueError(f"density must lie in (0, 1] (an acceptance probability), got "
                         f"{vals[bad][0]!r} at ({p[0]:.6g}, {p[1]:.6g}); divide it by its "
                         f"maximum")
    return vals


#: Graded interior particles keep more than this fraction of their own spacing
#: (spacing·sqrt(mean density/density)) from ∂D. Why: on the L shape (u = r^{2/3}
#: sin(2θ/3), ρ = (0.05/(r+0.05))^β, lsq with the local h) Halton points fall at 0.015
#: local spacings from the re-entrant corner, and the sequence is nested, so such a point
#: stays in every larger set; the shrink rule gives it h ≈ 0.02 s, its value is the fit's
#: extrapolation at the singular point, and it held δ still: β = 2, N = 4,000 / 16,000 /
#: 64,000, δ 3.05e-3 / 1.57e-3 / 7.56e-4 without the gap, 1.51e-3 / 8.12e-4 / 4.79e-4
#: with it (β = 1, 64,000: 1.96e-3 → 9.04e-4). The uniform MIN_GAP = 0 was measured on a
#: smooth problem, where such points are harmless.
GRADED_GAP = 0.25


def _generate_graded(domain: Domain, n: int, seed: int, part: tuple[int, int],
                     density) -> Particles:
    """Halton points in the box (3 dimensions: x, y and the acceptance draw t), kept when
    inside D and t < density(x, y), in sequence order until there are n."""
    area = float(domain.area)
    spacing = float(np.sqrt(area / n))
    x0, y0, x1, y1 = domain.bounds
    box = (x1 - x0) * (y1 - y0)
    a, b = _split(n, part)
    engine = _halton_engine(seed, d=3)
    # mean acceptance over D, from a fixed probe set (the same on every rank)
    probe = _halton_engine(seed + 1).random(4096)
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
    ba, bb = _split(len(bnd_all), part)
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


def _as_points(arr, name: str, d: int = 2) -> np.ndarray:
    try:
        pts = np.asarray(arr, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} particles must be an array of shape (n, {d}) of numbers"
                         ) from None
    if pts.ndim != 2 or pts.shape[1] != d:
        if pts.size == 0:
            return np.empty((0, d))
        raise ValueError(f"{name} particles must be an array of shape (n, {d}), got shape "
                         f"{pts.shape}")
    return pts


def from_arrays(
    domain: Domain,
    interior: np.ndarray,
    boundary: np.ndarray | None = None,
    spacing: float | None = None,
    id_offset: tuple[int, int] = (0, 0),
    totals: tuple[int, int] | None = None,
    comm: Any = None,
    *,
    tags: np.ndarray | None = None,
    normals: np.ndarray | None = None,
    dirichlet: np.ndarray | None = None,
    values: Any = None,
) -> Particles:
    """Particles from a user's own arrays (the whole set, or this rank's share).

    Parameters
    ----------
    domain : Domain
    interior : array_like, shape (n, 2)
        Interior particles, strictly inside ``domain``. A share may be empty (e.g. rank 0
        passes everything and the other ranks empty arrays).
    boundary : array_like, shape (m, 2), optional
        Particles on ∂D. If omitted (on every rank), boundary particles are placed along
        ∂D at about the mean interior spacing; with ``comm`` each rank keeps its block.
    spacing : float, optional
        The mean spacing dx (h = κ·dx); default sqrt(|D| / N), N the global count.
    id_offset, totals
        Without ``comm``, for a share of a distributed set: the first global interior and
        boundary id of this share, and the global counts (the defaults describe a set
        held whole). With ``comm`` they are computed (ignored if given).
    comm : mpi4py communicator, optional
        The ranks sharing the set. Collective: every rank must call; if one rank's data is
        bad, every rank raises (the others a :class:`~sphpetsc.parallel.collective.RankError`).
    tags : array_like, shape (m,), optional
        The boundary particles' tags, as names or as ids into the domain's
        :func:`~sphpetsc.geometry.domain.boundary_tags` (needs ``boundary``). Default: from the
        domain (:func:`~sphpetsc.geometry.domain.boundary_info`, with its corner rule); given tags
        have no corner tags.
    normals : array_like, shape (m, d), optional
        The boundary particles' outward unit normals (needs ``boundary``). Default: the
        domain's.
    dirichlet : array_like of bool, optional
        Particles flagged Dirichlet whatever the boundary conditions say (the free surface
        of ISPH, p = 0, which no geometry describes): a mask over ``interior`` (length n),
        or over ``interior`` then ``boundary`` (length n + m).
    values : float or array_like, optional
        Their values: one number, an array like ``dirichlet`` or one value per flagged
        particle; NaN, or the default None, means the problem's g at that particle.

    Raises
    ------
    ValueError
        For non-finite coordinates, interior particles outside or on ∂D, boundary particles
        off ∂D, duplicate particles (within a rank's share), no interior particle, or bad
        tags, normals, dirichlet flags or values.
    """
    from sphpetsc.parallel.collective import collective_errors

    with collective_errors(comm, "from_arrays"):
        _check_domain(domain)
        d = int(getattr(domain, "dim", 2))  # the domain's dimension
        placed = boundary is None  # boundary particles placed here, along ∂D
        interior = _as_points(interior, "interior", d)
        if boundary is not None:
            boundary = _as_points(boundary, "boundary", d)
        elif tags is not None or normals is not None:
            raise ValueError("tags= and normals= describe given boundary particles; pass "
                             "boundary= too")
        if comm is None and totals is None and len(interior) == 0:
            raise ValueError(
                f"interior particles must be a non-empty array of shape (n, 2), got shape "
                f"{interior.shape}"
            )
    if comm is not None:
        counts = comm.allgather((len(interior), None if boundary is None else len(boundary)))
        rank = comm.Get_rank()
        n_tot = sum(c[0] for c in counts)
        place = all(c[1] is None for c in counts)
        nb_counts = [c[1] or 0 for c in counts]
        id_offset = (sum(c[0] for c in counts[:rank]), sum(nb_counts[:rank]))
        totals = (n_tot, None if place else sum(nb_counts))
    with collective_errors(comm, "from_arrays"):
        n_tot = totals[0] if totals else len(interior)
        if n_tot < 1:
            raise ValueError("interior particles: every rank's share is empty; at least one "
                             "interior particle is needed")
        if spacing is None:
            spacing = float(np.sqrt(domain.area / n_tot))
        if not (isinstance(spacing, (int, float, np.floating, np.integer)) and spacing > 0
                and np.isfinite(spacing)):
            raise ValueError(f"spacing must be a positive number, got {spacing!r}")
        if comm is not None and totals[1] is None:  # placed along ∂D, each rank its block
            boundary, nb, ba = boundary_share(domain, spacing,
                                              (comm.Get_rank(), comm.Get_size()))
            id_offset = (id_offset[0], ba)
            totals = (n_tot, nb)
        elif boundary is None:
            boundary = domain.boundary_points(spacing)
        boundary = boundary.reshape(-1, interior.shape[1])
        validate(domain, interior, boundary, spacing)
        nb_tot = totals[1] if totals else len(boundary)
        points = np.vstack([interior, boundary])
        mask = np.zeros(len(points), dtype=bool)
        mask[len(interior):] = True
        from sphpetsc.geometry.domain import boundary_tags

        names = boundary_tags(domain)
        if placed and tags is None and normals is None:
            # the domain's own boundary points: its sample can tag them, if it has one
            tag_arr, corner, normal_arr, names = _tag_arrays(domain, points, mask, spacing)
        elif callable(getattr(domain, "boundary_info", None)) or len(names) == 1:
            tag_arr, corner, normal_arr, names = _tag_arrays(domain, points, mask)
        elif tags is not None and normals is not None:
            n_all = len(points)
            tag_arr = np.full(n_all, -1, dtype=np.int16)
            corner = np.full(n_all, -1, dtype=np.int16)
            normal_arr = np.zeros(points.shape)
        elif tags is not None or normals is not None:
            raise ValueError(f"a {type(domain).__name__} cannot tag given boundary points "
                             "(it has no boundary_info): pass both tags= and normals=")
        else:  # its own sample can tag only its own points: these carry no tags
            tag_arr = corner = normal_arr = None
            names = ()
        if tags is not None:
            tag_arr[mask] = _user_tags(tags, names, len(boundary))
            corner[mask] = -1
        if normals is not None:
            normal_arr[mask] = _user_normals(normals, len(boundary), points.shape[1])
        flags, vals = _user_dirichlet(dirichlet, values, len(interior), len(boundary))
    ids = np.concatenate(
        [id_offset[0] + np.arange(len(interior)), n_tot + id_offset[1] + np.arange(len(boundary))]
    ).astype(np.int64)
    return Particles(points, mask, ids, float(spacing), n_tot, nb_tot, "user", domain, comm,
                     tags=tag_arr, corner_tags=corner, normals=normal_arr, tag_names=names,
                     dirichlet=flags, dirichlet_values=vals)


def _user_tags(tags, names: tuple[str, ...], m: int) -> np.ndarray:
    """Tag ids (int16, (m,)) from names or ids, each checked against ``names``."""
    arr = np.asarray(tags)
    if arr.shape != (m,):
        raise ValueError(f"tags must have one entry per boundary particle, shape ({m},), got "
                         f"shape {arr.shape}")
    known = ", ".join(("all", *names))
    if arr.dtype.kind in "US" or arr.dtype == object:
        lookup = {n: i for i, n in enumerate(names)}
        bad = [t for t in arr.tolist() if t not in lookup]
        if bad:
            raise ValueError(f"unknown boundary tag {bad[0]!r} in tags; this domain's tags are "
                             f"{known}")
        return np.array([lookup[t] for t in arr.tolist()], dtype=np.int16)
    if arr.dtype.kind not in "iu" and not (arr.dtype.kind == "f" and np.all(arr == np.round(arr))):
        raise ValueError(f"tags must be tag names or integer ids, got dtype {arr.dtype}")
    bad = (arr < 0) | (arr >= len(names))
    if np.any(bad):
        raise ValueError(f"tag id {arr[bad][0]!r} is out of range: this domain has "
                         f"{len(names)} tag(s) ({known})")
    return arr.astype(np.int16)


def _user_normals(normals, m: int, d: int) -> np.ndarray:
    """Given outward normals, checked to be (m, d), finite and of unit length."""
    try:
        arr = np.asarray(normals, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"normals must be an array of shape ({m}, {d}) of numbers") from None
    if arr.shape != (m, d):
        raise ValueError(f"normals must have shape ({m}, {d}) (one per boundary particle), "
                         f"got shape {arr.shape}")
    length = np.linalg.norm(arr, axis=1) if m else np.ones(0)
    bad = ~np.isfinite(length) | (np.abs(length - 1.0) > 1e-6)
    if np.any(bad):
        k = int(np.flatnonzero(bad)[0])
        raise ValueError(f"normals must be unit vectors: normal {k} has length {length[k]:.6g}")
    return arr


def _user_dirichlet(dirichlet, values, n: int, m: int):
    """The Dirichlet flags (bool, (n + m,)) and values (NaN where not given), or Nones."""
    if dirichlet is None:
        if values is not None:
            raise ValueError("values= are the values of particles flagged dirichlet=; pass "
                             "the mask too")
        return None, None
    flags = np.asarray(dirichlet)
    if flags.ndim != 1 or len(flags) not in (n, n + m):
        lengths = f"{n} (interior)" + (f" or {n + m} (interior, then boundary)" if m else "")
        raise ValueError(f"dirichlet must be a mask of length {lengths}, got shape "
                         f"{flags.shape}")
    if flags.dtype != bool:
        if not np.all((flags == 0) | (flags == 1)):
            raise ValueError("dirichlet must be a mask of booleans (or 0/1)")
        flags = flags.astype(bool)
    full = np.zeros(n + m, dtype=bool)
    full[:len(flags)] = flags
    vals = np.full(n + m, np.nan)
    if values is not None:
        v = np.asarray(values, dtype=float)
        if v.ndim == 0:
            vals[full] = float(v)
        elif v.shape == (len(flags),):
            vals[:len(flags)] = np.where(flags, v, np.nan)
        elif v.shape == (int(flags.sum()),):
            vals[full] = v
        else:
            raise ValueError(f"values must be one number, {len(flags)} values (like "
                             f"dirichlet) or {int(flags.sum())} (one per flagged particle), "
                             f"got shape {v.shape}")
        if np.any(np.isinf(vals)):
            raise ValueError("values of the particles flagged dirichlet must be finite (NaN: "
                             "the problem's g there)")
    return full, vals


def validate(domain: Domain, interior: np.ndarray, boundary: np.ndarray, spacing: float) -> None:
    """Raise ``ValueError`` naming the first problem with a set of particles."""
    for name, pts in (("interior", interior), ("boundary", boundary)):
        if not np.all(np.isfinite(pts)):
            raise ValueError(f"{name} particles contain NaN or infinite coordinates")
    tol = 1e-9 * spacing
    d = domain.distance(interior) if len(interior) else np.empty(0)
    bad = np.flatnonzero(d <= tol)
    if bad.size:
        p = interior[bad[0]]
        where = "outside the domain" if d[bad[0]] < -tol else "on the boundary"
        raise ValueError(
            f"{bad.size} interior particle(s) lie {where}, e.g. ({p[0]:.6g}, {p[1]:.6g}); "
            f"interior particles must be strictly inside the domain {domain!r} "
            f"(pass points on ∂D as boundary particles)"
        )
    if len(boundary):
        db = np.abs(domain.distance(boundary))
        bad = np.flatnonzero(db > tol)
        if bad.size:
            p = boundary[bad[0]]
            raise ValueError(
                f"{bad.size} boundary particle(s) are not on ∂D, e.g. ({p[0]:.6g}, {p[1]:.6g})"
            )
    dup = find_duplicates(np.vstack([interior, boundary]), tol)
    if dup.size:
        p = np.vstack([interior, boundary])[dup[0, 0]]
        raise ValueError(
            f"{len(dup)} pair(s) of duplicate particles (closer than {tol:.3g}), e.g. at "
            f"({p[0]:.6g}, {p[1]:.6g}); remove the duplicates"
        )


def find_duplicates(points: np.ndarray, tol: float) -> np.ndarray:
    """Index pairs (k, 2) of points closer than ``tol``."""
    if len(points) < 2:
        return np.empty((0, 2), dtype=np.int64)
    return cKDTree(points).query_pairs(tol, output_type="ndarray")
