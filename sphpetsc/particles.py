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
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from .domain import Domain, Rectangle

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

    def __len__(self) -> int:
        return len(self.ids)

    @property
    def interior(self) -> np.ndarray:
        """Points of the interior particles held here."""
        return self.points[~self.boundary]

    def take(self, index: np.ndarray) -> Particles:
        """The subset ``index`` (a mask or indices), with the same global metadata."""
        return replace(
            self, points=self.points[index], boundary=self.boundary[index], ids=self.ids[index]
        )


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


def generate(
    domain: Domain,
    n: int,
    layout: str = "halton",
    seed: int = 0,
    part: tuple[int, int] = (0, 1),
) -> Particles:
    """Make ``n`` interior particles in ``domain`` and boundary particles along ∂D.

    Parameters
    ----------
    domain : Domain
        Grid and jitter layouts need a :class:`~sphpetsc.domain.Rectangle`.
    n : int
        Requested number of interior particles (unknowns). ``grid``/``jitter`` round it to
        a full lattice; the returned ``n_interior`` is the count made.
    layout : {'grid', 'jitter', 'halton'}
    seed : int
        Seed of the jitter and of the Halton scrambling.
    part : (rank, size)
        Make only the ``rank``-th of ``size`` contiguous blocks of ids (interior and
        boundary separately). The union over ranks equals the ``(0, 1)`` result.

    Returns
    -------
    Particles
    """
    n = _check_count(n)
    if layout not in LAYOUTS:
        raise ValueError(f"layout must be one of {list(LAYOUTS)}, got {layout!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    if (not isinstance(part, tuple) or len(part) != 2
            or not all(isinstance(v, (int, np.integer)) and not isinstance(v, bool) for v in part)
            or not 0 <= part[0] < part[1]):
        raise ValueError(f"part must be (rank, size) with 0 ≤ rank < size, got {part!r}")
    if layout in ("grid", "jitter"):
        if not isinstance(domain, Rectangle):
            raise ValueError(
                f"layout {layout!r} needs a rectangular domain; use layout 'halton' for "
                f"{type(domain).__name__}"
            )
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
        bnd_all = domain.boundary_points_counts(nx + 1, ny + 1)
        spacing = float(np.sqrt(dx * dy))
    else:
        from scipy.stats import qmc

        n_int = n
        a, b = _split(n_int, part)
        try:
            engine = qmc.Halton(d=2, scramble=True, rng=np.random.default_rng(seed))
        except TypeError:  # scipy < 1.15 names it seed
            engine = qmc.Halton(d=2, scramble=True, seed=np.random.default_rng(seed))
        if a:
            engine.fast_forward(a)
        unit = engine.random(b - a)
        x0, y0, x1, y1 = domain.bounds
        pts = np.column_stack([x0 + (x1 - x0) * unit[:, 0], y0 + (y1 - y0) * unit[:, 1]])
        if not isinstance(domain, Rectangle):
            raise NotImplementedError("halton layout in non-rectangular domains")
        spacing = float(np.sqrt(domain.area / n_int))
        bnd_all = domain.boundary_points(spacing)
    nb = len(bnd_all)
    ba, bb = _split(nb, part)
    points = np.vstack([pts, bnd_all[ba:bb]])
    boundary = np.zeros(len(points), dtype=bool)
    boundary[len(pts):] = True
    ids = np.concatenate([np.arange(a, b), n_int + np.arange(ba, bb)]).astype(np.int64)
    return Particles(points, boundary, ids, spacing, n_int, nb, layout, domain)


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


def from_arrays(
    domain: Domain,
    interior: np.ndarray,
    boundary: np.ndarray | None = None,
    spacing: float | None = None,
    id_offset: tuple[int, int] = (0, 0),
    totals: tuple[int, int] | None = None,
) -> Particles:
    """Particles from a user's own arrays.

    Parameters
    ----------
    domain : Domain
    interior : array_like, shape (n, 2)
        Interior particles, strictly inside ``domain``.
    boundary : array_like, shape (m, 2), optional
        Particles on ∂D. If omitted, boundary particles are placed along ∂D at about the
        mean interior spacing.
    spacing : float, optional
        The mean spacing dx (h = κ·dx); default sqrt(|D| / N).
    id_offset, totals
        For a share of a distributed set: the first global interior and boundary id of this
        share, and the global counts (the defaults describe a set held whole).

    Raises
    ------
    ValueError
        For non-finite coordinates, interior particles outside or on ∂D, boundary particles
        off ∂D, or duplicate particles.
    """
    interior = np.asarray(interior, dtype=float)
    if interior.ndim != 2 or interior.shape[1] != 2 or len(interior) == 0:
        raise ValueError(
            f"interior particles must be a non-empty array of shape (n, 2), got shape "
            f"{interior.shape}"
        )
    n_tot = totals[0] if totals else len(interior)
    if spacing is None:
        spacing = float(np.sqrt(domain.area / n_tot))
    if not (spacing > 0 and np.isfinite(spacing)):
        raise ValueError(f"spacing must be a positive number, got {spacing!r}")
    if boundary is None:
        boundary = domain.boundary_points(spacing)
    boundary = np.asarray(boundary, dtype=float).reshape(-1, 2)
    validate(domain, interior, boundary, spacing)
    points = np.vstack([interior, boundary])
    mask = np.zeros(len(points), dtype=bool)
    mask[len(interior):] = True
    nb_tot = totals[1] if totals else len(boundary)
    ids = np.concatenate(
        [id_offset[0] + np.arange(len(interior)), n_tot + id_offset[1] + np.arange(len(boundary))]
    ).astype(np.int64)
    return Particles(points, mask, ids, float(spacing), n_tot, nb_tot, "user", domain)


def validate(domain: Domain, interior: np.ndarray, boundary: np.ndarray, spacing: float) -> None:
    """Raise ``ValueError`` naming the first problem with a set of particles."""
    for name, pts in (("interior", interior), ("boundary", boundary)):
        if not np.all(np.isfinite(pts)):
            raise ValueError(f"{name} particles contain NaN or infinite coordinates")
    tol = 1e-9 * spacing
    d = domain.distance(interior)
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
