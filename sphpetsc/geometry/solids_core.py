"""The shared part of the 3D solids: :class:`Solid`, boundary tags and normals, unions and
differences (the shapes themselves are in :mod:`sphpetsc.geometry.solids`).

Tags and normals, as the 2D domains have them (:func:`sphpetsc.geometry.protocol.boundary_info`):
``boundary_tags()`` lists the names of the parts of ∂D in tag-id order (``all`` implicit),
and ``boundary_info(points)`` gives each point on ∂D its tag id, a corner tag and its
outward unit normal. The rule where tagged parts meet (box edges and corners, cylinder
rims, the curve where the parts of a union or difference meet): a point within a relative
1e-9 of several parts belongs to the *first* of them in tag order, its ``corner_tags``
entry is the second (−1 where it touches one part only), and its normal is the normalised
sum of those parts' outward normals (the bisector at an edge, the diagonal at a box
corner: it points out of D at convex and re-entrant creases alike). So a box edge between
``x0`` and ``y1`` is ``x0`` with corner tag ``y1``, the corner (0, 0, 0) is ``x0`` with
corner tag ``y0``; the third face at a box corner (``z0`` there) is listed by
:meth:`Solid.touching` but has no slot in :class:`~sphpetsc.geometry.protocol.BoundaryInfo`.
``boundary_sample(spacing)`` tags and orients its points with ``boundary_info``, so the
two always agree and the tags partition the sample.

Unions and differences combine the parts' signed distances by max / min. That is exact
wherever the nearest point of a part's boundary lies on the composite's boundary, and
otherwise a *lower bound* of the distance inside D, which keeps the shrink rule's nodes
inside D. ``project`` goes to the nearer of the parts' nearest points that lie on the
composite's boundary; where neither does (a point deep in the overlap of a union), to the
nearer of the two, which is then not on ∂D (tests check projections on the primitives
only). Their volume is a quasi-Monte Carlo estimate (2²⁰ Halton points) unless given, and
their surface area an estimate from a fine boundary sample.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sphpetsc.geometry.protocol import ALL, BoundaryInfo, block_indices, unit_rows

__all__ = ["BoundarySample", "Difference", "Solid", "Union", "as_points", "crease_info",
           "fibonacci_sphere"]

_GOLDEN = np.pi * (3.0 - np.sqrt(5.0))  # the golden angle
#: Relative to the bounding box: a point this close to a part of ∂D is on it.
ON_SURFACE = 1e-9


@dataclass(frozen=True)
class BoundarySample:
    """Boundary particles with their outward unit normals and tags.

    Attributes
    ----------
    points, normals : ndarray (n, 3)
    tags : dict of str → ndarray of int
        Indices into ``points`` per tag; ``all`` holds every index.
    """

    points: np.ndarray
    normals: np.ndarray
    tags: dict[str, np.ndarray] = field(default_factory=dict)


def as_points(points) -> np.ndarray:
    """``points`` as a float array (n, 3)."""
    return np.asarray(points, dtype=float).reshape(-1, 3)


def fibonacci_sphere(n: int, k: np.ndarray | None = None) -> np.ndarray:
    """Points ``k`` (default all) of the n-point spherical Fibonacci lattice (unit
    sphere): z_k = 1 − (2k + 1)/n, longitude k × the golden angle."""
    k = np.arange(n) if k is None else np.asarray(k)
    z = 1.0 - (2.0 * k + 1.0) / n
    rho = np.sqrt(np.clip(1.0 - z * z, 0.0, None))
    phi = k * _GOLDEN
    return np.column_stack([rho * np.cos(phi), rho * np.sin(phi), z])


def crease_info(gap: np.ndarray, normals: np.ndarray, tol: float) -> BoundaryInfo:
    """Tags and normals of points from their distances to each tagged part of ∂D.

    Parameters
    ----------
    gap : ndarray (m, T)
        |distance| of each point to part t (in tag order; ``inf`` where t cannot hold it).
    normals : ndarray (m, T, 3)
        Part t's outward unit normal at the point.
    tol : float
        A point within ``tol`` of a part is on it; each point is on its nearest part too.

    Returns
    -------
    BoundaryInfo
        The first part the point is on, the second as its corner tag (−1 if none), the
        normalised sum of the normals of every part it is on (module docstring).
    """
    m = gap.shape[0]
    rows = np.arange(m)
    on = gap <= tol
    if m:
        on[rows, np.argmin(gap, axis=1)] = True
    owner = np.argmax(on, axis=1)
    rest = on.copy()
    rest[rows, owner] = False
    corner = np.where(rest.any(axis=1), np.argmax(rest, axis=1), -1)
    nrm = unit_rows(np.einsum("mt,mtk->mk", on.astype(float), normals))
    return BoundaryInfo(owner.astype(np.int16), corner.astype(np.int16), nrm)


class Solid:
    """The shared part of the solids: aliases, the tag protocol and the operators
    ``a - b`` (:class:`Difference`) and ``a | b`` (:class:`Union`)."""

    dim = 3

    @property
    def measure(self) -> float:
        """|D| (the volume), the name a dimension-free caller uses."""
        return self.volume

    @property
    def area(self) -> float:
        """|D|, the :class:`~sphpetsc.geometry.protocol.Domain` protocol's name for the
        measure of D (in 3D the volume), so a solid answers the protocol."""
        return self.volume

    @property
    def perimeter(self) -> float:
        """|∂D|, the protocol's name (in 3D the surface area)."""
        return self.surface_area

    @property
    def tolerance(self) -> float:
        """Points closer than this to a part of ∂D are on it (relative 1e-9)."""
        lo, hi = np.array(self.bounds[:3]), np.array(self.bounds[3:])
        return ON_SURFACE * float(np.max(hi - lo))

    def inside(self, points) -> np.ndarray:
        """True for points strictly inside D."""
        return self.distance(points) > 0.0

    def contains(self, points) -> np.ndarray:
        """The same as :meth:`inside` (the 2D Polygon's name)."""
        return self.inside(points)

    def boundary_points(self, spacing: float) -> np.ndarray:
        return self.boundary_block(spacing)

    def boundary_count(self, spacing: float) -> int:
        return len(self.boundary_sample(spacing).points)

    def boundary_block(self, spacing: float, start: int = 0, stop: int | None = None
                       ) -> np.ndarray:
        pts = self.boundary_sample(spacing).points
        return pts[block_indices(len(pts), start, stop)]

    def tags(self) -> tuple[str, ...]:
        """The boundary tags (``all`` included)."""
        raise NotImplementedError

    def boundary_tags(self) -> tuple[str, ...]:
        """The names of the parts of ∂D in tag-id order (``all`` implicit, not listed)."""
        return tuple(t for t in self.tags() if t != ALL)

    def boundary_info(self, points) -> BoundaryInfo:
        """Tags, corner tags and outward unit normals of points on ∂D (module docstring)."""
        p = as_points(points)
        gap, nrm = self.part_distances(p)
        return crease_info(gap, nrm, self.tolerance)

    def part_distances(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(m, T) distances of the points to each tagged part and (m, T, 3) normals."""
        raise NotImplementedError

    def touching(self, points) -> np.ndarray:
        """(m, T) True where a point lies on tagged part t (all of them: a box corner
        touches three faces, whereas ``boundary_info`` names two)."""
        gap, _ = self.part_distances(as_points(points))
        return gap <= self.tolerance

    def tagged_sample(self, points: np.ndarray) -> BoundarySample:
        """A :class:`BoundarySample` of ``points`` on ∂D, tagged and oriented by
        :meth:`boundary_info`."""
        info = self.boundary_info(points)
        tags = {name: np.flatnonzero(info.tags == k)
                for k, name in enumerate(self.boundary_tags())}
        tags[ALL] = np.arange(len(points))
        return BoundarySample(points, info.normals, tags)

    def boundary_sample(self, spacing: float) -> BoundarySample:
        """Boundary points about ``spacing`` apart with their normals and tags."""
        return self.tagged_sample(self.boundary_block(spacing))

    def __sub__(self, other: Solid) -> Difference:
        return Difference(self, other)

    def __or__(self, other: Solid) -> Union:
        return Union(self, other)


# ---------------------------------------------------------------------------- CSG


def _qmc_volume(inside, bounds, n: int = 1 << 20) -> float:
    from scipy.stats import qmc

    lo, hi = np.array(bounds[:3]), np.array(bounds[3:])
    u = qmc.Halton(d=3, scramble=False).random(n)
    return float(np.prod(hi - lo) * inside(lo + u * (hi - lo)).mean())


class _Composite(Solid):
    def __init__(self, a: Solid, b: Solid, volume: float | None = None):
        for part in (a, b):
            if getattr(part, "dim", None) != 3:
                raise ValueError(f"a 3D composite needs 3D solids, got {type(part).__name__}")
        self.a, self.b = a, b
        self._volume = volume
        self._tol = self.tolerance

    @property
    def volume(self) -> float:
        if self._volume is None:
            self._volume = _qmc_volume(self.inside, self.bounds)
        return self._volume

    @property
    def surface_area(self) -> float:
        """|∂D|, estimated: each part's area times the fraction of a fine sample of its
        boundary that lies on the composite's boundary."""
        lo, hi = np.array(self.bounds[:3]), np.array(self.bounds[3:])
        spacing = float(np.linalg.norm(hi - lo)) / 200.0
        pa, pb = self.a.boundary_block(spacing), self.b.boundary_block(spacing)
        ka, kb = self._keep(pa, pb)
        return float(self.a.surface_area * ka.mean() + self.b.surface_area * kb.mean())

    def _pick(self, p: np.ndarray, cands: list[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
        """The nearest of the candidate projections that lie on the composite's boundary
        (the nearest of all where none does)."""
        dist = np.stack([np.where(ok, np.linalg.norm(c - p, axis=1), np.inf)
                         for c, ok in cands])
        fall = np.stack([np.linalg.norm(c - p, axis=1) for c, _ in cands])
        best = np.where(np.isfinite(dist).any(axis=0), np.argmin(dist, axis=0),
                        np.argmin(fall, axis=0))
        return np.stack([c for c, _ in cands])[best, np.arange(len(p))]

    def boundary_block(self, spacing: float, start: int = 0, stop: int | None = None
                       ) -> np.ndarray:
        pa, pb = self.a.boundary_block(spacing), self.b.boundary_block(spacing)
        ka, kb = self._keep(pa, pb)
        pts = np.vstack([pa[ka], pb[kb]])
        return pts[block_indices(len(pts), start, stop)]

    def part_distances(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Each part's tags, where the point lies on that part's share of ∂D (``inf``
        elsewhere, unless it is on neither share: then the nearer part's)."""
        p = as_points(points)
        names = self.boundary_tags()
        gap = np.full((len(p), len(names)), np.inf)
        nrm = np.zeros((len(p), len(names), 3))
        da, db = self.a.distance(p), self.b.distance(p)
        on_a, on_b = self._shares(da, db)
        neither = ~(on_a | on_b)
        on_a |= neither & (np.abs(da) <= np.abs(db))
        on_b |= neither & (np.abs(da) > np.abs(db))
        for part, on, prefix, sign in ((self.a, on_a, "", 1.0),
                                       (self.b, on_b, self._prefix, self._flip)):
            sel = np.flatnonzero(on)
            if not len(sel):
                continue
            pg, pn = part.part_distances(p[sel])
            cols = [names.index(prefix + t) for t in part.boundary_tags()]
            for j, c in enumerate(cols):  # union: a shared name keeps the nearer part
                closer = pg[:, j] < gap[sel, c]
                gap[sel[closer], c] = pg[closer, j]
                nrm[sel[closer], c] = sign * pn[closer, j]
        return gap, nrm


class Union(_Composite):
    """A ∪ B. Boundary: ∂A outside B and ∂B outside A; tags merged by name."""

    _prefix, _flip = "", 1.0

    @property
    def bounds(self) -> tuple[float, ...]:
        ba, bb = self.a.bounds, self.b.bounds
        return (*np.minimum(ba[:3], bb[:3]), *np.maximum(ba[3:], bb[3:]))

    def distance(self, points) -> np.ndarray:
        p = as_points(points)
        return np.maximum(self.a.distance(p), self.b.distance(p))

    def project(self, points) -> np.ndarray:
        p = as_points(points)
        pa, pb = self.a.project(p), self.b.project(p)
        return self._pick(p, [(pa, self.b.distance(pa) <= self._tol),
                              (pb, self.a.distance(pb) <= self._tol)])

    def tags(self) -> tuple[str, ...]:
        names = [t for t in (*self.a.tags(), *self.b.tags()) if t != ALL]
        return (*dict.fromkeys(names), ALL)

    def _shares(self, da: np.ndarray, db: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        # on ∂A outside B, on ∂B outside A (a crease point is on both)
        t = self._tol
        return (np.abs(da) <= t) & (db <= t), (np.abs(db) <= t) & (da <= t)

    def _keep(self, pa: np.ndarray, pb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        # a point on both surfaces is sampled once, on ∂A
        return self.b.distance(pa) <= self._tol, self.a.distance(pb) < -self._tol


class Difference(_Composite):
    """A ∖ B. Boundary: ∂A outside B, and ∂B inside A (normals flipped, tags prefixed
    ``hole.``)."""

    _prefix, _flip = "hole.", -1.0

    @property
    def bounds(self) -> tuple[float, ...]:
        return self.a.bounds

    def distance(self, points) -> np.ndarray:
        p = as_points(points)
        return np.minimum(self.a.distance(p), -self.b.distance(p))

    def project(self, points) -> np.ndarray:
        p = as_points(points)
        pa, pb = self.a.project(p), self.b.project(p)
        return self._pick(p, [(pa, self.b.distance(pa) <= self._tol),
                              (pb, self.a.distance(pb) >= -self._tol)])

    def tags(self) -> tuple[str, ...]:
        names = [t for t in self.a.tags() if t != ALL]
        names += [f"hole.{t}" for t in self.b.tags() if t != ALL]
        return (*names, ALL)

    def _shares(self, da: np.ndarray, db: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        # on ∂A outside B, on ∂B inside A (a crease point is on both)
        t = self._tol
        return (np.abs(da) <= t) & (db <= t), (np.abs(db) <= t) & (da >= -t)

    def _keep(self, pa: np.ndarray, pb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        # strictly: a point of ∂B on ∂A (a hole touching the outside) is sampled on ∂A
        return self.b.distance(pa) <= self._tol, self.a.distance(pb) > self._tol
