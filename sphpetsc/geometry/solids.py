"""Solids D ⊂ R³: box, ball, spherical shell, cylinder, and their unions and differences.

They answer what the 2D :class:`sphpetsc.geometry.domain.Domain` protocol asks, with the same
method names where they exist, for points of shape (n, 3):

- ``dim`` (3), ``bounds`` (xmin, ymin, zmin, xmax, ymax, zmax), ``volume`` (and
  ``measure``, the same: |D| in any dimension), ``surface_area``;
- ``distance(points)``: signed distance to ∂D, positive inside;
- ``inside(points)`` (alias ``contains``): strictly inside;
- ``project(points)``: the nearest point of ∂D;
- ``boundary_points(spacing)``, ``boundary_count(spacing)``,
  ``boundary_block(spacing, start, stop)``: boundary particles about ``spacing`` apart in
  a fixed order, or just the block [start, stop) of that order (each rank builds its own
  share without the others);
- ``boundary_sample(spacing)``: the same points with outward unit normals and tags
  (``tags()`` lists the names; ``all`` is every point).

Boundary points are analytic: a lattice on each face of a box (edges and corners once,
owned by the first face of the order x0, x1, y0, y1, z0, z1), a spherical Fibonacci
lattice on a sphere (point k of n at height 1 − (2k + 1)/n and longitude k times the
golden angle: about equal areas, and any block is computed from its indices alone).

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

__all__ = [
    "Ball",
    "BoundarySample",
    "Box",
    "Cylinder",
    "Difference",
    "Shell",
    "Solid",
    "Union",
    "fibonacci_sphere",
]

_GOLDEN = np.pi * (3.0 - np.sqrt(5.0))  # the golden angle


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


def _points(points) -> np.ndarray:
    return np.asarray(points, dtype=float).reshape(-1, 3)


def _spacing(spacing: float) -> float:
    if not (np.isfinite(spacing) and spacing > 0):
        raise ValueError(f"boundary spacing must be positive, got {spacing!r}")
    return float(spacing)


def _block(total: int, start: int, stop: int | None) -> np.ndarray:
    stop = total if stop is None else stop
    if not 0 <= start <= stop <= total:
        raise ValueError(f"boundary block [{start}, {stop}) is not within [0, {total})")
    return np.arange(start, stop, dtype=np.int64)


def _finite(name: str, **vals: float) -> None:
    bad = {k: v for k, v in vals.items()
           if not (isinstance(v, (int, float, np.integer, np.floating)) and np.isfinite(v))}
    if bad:
        raise ValueError(f"{name} needs finite numbers, got {bad}")


def fibonacci_sphere(n: int, k: np.ndarray | None = None) -> np.ndarray:
    """Points ``k`` (default all) of the n-point spherical Fibonacci lattice (unit
    sphere): z_k = 1 − (2k + 1)/n, longitude k × the golden angle."""
    k = np.arange(n) if k is None else np.asarray(k)
    z = 1.0 - (2.0 * k + 1.0) / n
    rho = np.sqrt(np.clip(1.0 - z * z, 0.0, None))
    phi = k * _GOLDEN
    return np.column_stack([rho * np.cos(phi), rho * np.sin(phi), z])


class Solid:
    """The shared part of the solids: aliases and the sample-based boundary protocol."""

    dim = 3

    @property
    def measure(self) -> float:
        """|D| (the volume), the name a dimension-free caller uses."""
        return self.volume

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
        return pts[_block(len(pts), start, stop)]

    def tags(self) -> tuple[str, ...]:
        """The boundary tags (``all`` included)."""
        raise NotImplementedError

    def __sub__(self, other: Solid) -> Difference:
        return Difference(self, other)

    def __or__(self, other: Solid) -> Union:
        return Union(self, other)


# ---------------------------------------------------------------------------- box


@dataclass(frozen=True)
class Box(Solid):
    """The box [x0, x1] × [y0, y1] × [z0, z1]; faces tagged ``x0`` … ``z1``."""

    x0: float = 0.0
    y0: float = 0.0
    z0: float = 0.0
    x1: float = 1.0
    y1: float = 1.0
    z1: float = 1.0

    def __post_init__(self):
        _finite("box", x0=self.x0, y0=self.y0, z0=self.z0, x1=self.x1, y1=self.y1, z1=self.z1)
        if not (self.x1 > self.x0 and self.y1 > self.y0 and self.z1 > self.z0):
            raise ValueError(f"box has zero volume: it needs x0 < x1, y0 < y1 and z0 < z1, got "
                             f"({self.x0}, {self.y0}, {self.z0}) to "
                             f"({self.x1}, {self.y1}, {self.z1})")

    @property
    def lo(self) -> np.ndarray:
        return np.array([self.x0, self.y0, self.z0])

    @property
    def hi(self) -> np.ndarray:
        return np.array([self.x1, self.y1, self.z1])

    @property
    def bounds(self) -> tuple[float, ...]:
        return (self.x0, self.y0, self.z0, self.x1, self.y1, self.z1)

    @property
    def volume(self) -> float:
        return float(np.prod(self.hi - self.lo))

    @property
    def surface_area(self) -> float:
        a, b, c = self.hi - self.lo
        return float(2.0 * (a * b + b * c + a * c))

    def distance(self, points) -> np.ndarray:
        p = _points(points)
        inner = np.minimum((p - self.lo).min(axis=1), (self.hi - p).min(axis=1))
        out = np.maximum(np.maximum(self.lo - p, p - self.hi), 0.0)
        return np.where(inner >= 0.0, inner, -np.linalg.norm(out, axis=1))

    def project(self, points) -> np.ndarray:
        p = np.clip(_points(points), self.lo, self.hi)
        # a point inside (or clipped onto the box) goes to its nearest face
        d = np.column_stack([p - self.lo, self.hi - p])  # (n, 6): x0 y0 z0 x1 y1 z1
        face = np.argmin(d, axis=1)
        axis, upper = face % 3, face >= 3
        rows = np.arange(len(p))
        p[rows, axis] = np.where(upper, self.hi[axis], self.lo[axis])
        return p

    def counts(self, spacing: float) -> tuple[int, int, int]:
        """Lattice segments along x, y, z for boundary points about ``spacing`` apart."""
        s = _spacing(spacing)
        return tuple(max(1, round(float(v) / s)) for v in self.hi - self.lo)

    def tags(self) -> tuple[str, ...]:
        return ("x0", "x1", "y0", "y1", "z0", "z1", "all")

    def _faces(self, spacing: float):
        """Per face in tag order: (axis, upper, ranges of the two other lattice indices)."""
        nx, ny, nz = self.counts(spacing)
        return [
            (0, False, (0, ny + 1), (0, nz + 1)), (0, True, (0, ny + 1), (0, nz + 1)),
            (1, False, (1, nx), (0, nz + 1)), (1, True, (1, nx), (0, nz + 1)),
            (2, False, (1, nx), (1, ny)), (2, True, (1, nx), (1, ny)),
        ], (nx, ny, nz)

    def boundary_count(self, spacing: float) -> int:
        faces, _ = self._faces(spacing)
        return int(sum(max(0, b[1] - b[0]) * max(0, c[1] - c[0]) for _, _, b, c in faces))

    def _block_with_faces(self, spacing: float, start: int, stop: int | None):
        faces, n = self._faces(spacing)
        sizes = [max(0, b[1] - b[0]) * max(0, c[1] - c[0]) for _, _, b, c in faces]
        k = _block(sum(sizes), start, stop)
        ends = np.cumsum(sizes)
        face = np.searchsorted(ends, k, side="right")
        local = k - (ends - sizes)[face]
        pts = np.empty((len(k), 3))
        step = (self.hi - self.lo) / np.array(n)
        for f, (axis, upper, (b0, b1), (c0, _c1)) in enumerate(faces):
            sel = face == f
            if not sel.any():
                continue
            others = [a for a in range(3) if a != axis]
            width = b1 - b0
            i1 = b0 + local[sel] % width
            i2 = c0 + local[sel] // width
            pts[sel, axis] = self.hi[axis] if upper else self.lo[axis]
            # the last lattice index lands on the far face exactly (no rounding drift)
            pts[sel, others[0]] = np.where(i1 == n[others[0]], self.hi[others[0]],
                                           self.lo[others[0]] + i1 * step[others[0]])
            pts[sel, others[1]] = np.where(i2 == n[others[1]], self.hi[others[1]],
                                           self.lo[others[1]] + i2 * step[others[1]])
        return pts, face

    def boundary_block(self, spacing: float, start: int = 0, stop: int | None = None
                       ) -> np.ndarray:
        return self._block_with_faces(spacing, start, stop)[0]

    def boundary_sample(self, spacing: float) -> BoundarySample:
        pts, face = self._block_with_faces(spacing, 0, None)
        normals = np.zeros_like(pts)
        normals[np.arange(len(pts)), face // 2] = np.where(face % 2 == 1, 1.0, -1.0)
        tags = {name: np.flatnonzero(face == f) for f, name in enumerate(self.tags()[:6])}
        tags["all"] = np.arange(len(pts))
        return BoundarySample(pts, normals, tags)


# ---------------------------------------------------------------------------- ball, shell


def _sphere_count(r: float, spacing: float) -> int:
    # one point per spacing² of area (the interior spacing's cell face), at least 12
    return max(12, round(4.0 * np.pi * r * r / _spacing(spacing) ** 2))


def _onto_sphere(p: np.ndarray, c: np.ndarray, r: float) -> np.ndarray:
    v = p - c
    n = np.linalg.norm(v, axis=1)
    safe = np.where(n > 0, n, 1.0)
    u = np.where((n > 0)[:, None], v / safe[:, None], np.array([0.0, 0.0, 1.0]))
    return c + r * u


@dataclass(frozen=True)
class Ball(Solid):
    """The ball |x − c| < r; its sphere is tagged ``boundary``."""

    cx: float = 0.0
    cy: float = 0.0
    cz: float = 0.0
    r: float = 1.0

    def __post_init__(self):
        _finite("ball", cx=self.cx, cy=self.cy, cz=self.cz, r=self.r)
        if not self.r > 0:
            raise ValueError(f"ball needs a radius r > 0, got r={self.r}")

    @property
    def centre(self) -> np.ndarray:
        return np.array([self.cx, self.cy, self.cz])

    @property
    def bounds(self) -> tuple[float, ...]:
        c, r = self.centre, self.r
        return (*(c - r), *(c + r))

    @property
    def volume(self) -> float:
        return float(4.0 / 3.0 * np.pi * self.r**3)

    @property
    def surface_area(self) -> float:
        return float(4.0 * np.pi * self.r**2)

    def distance(self, points) -> np.ndarray:
        return self.r - np.linalg.norm(_points(points) - self.centre, axis=1)

    def project(self, points) -> np.ndarray:
        return _onto_sphere(_points(points), self.centre, self.r)

    def tags(self) -> tuple[str, ...]:
        return ("boundary", "all")

    def boundary_count(self, spacing: float) -> int:
        return _sphere_count(self.r, spacing)

    def boundary_block(self, spacing: float, start: int = 0, stop: int | None = None
                       ) -> np.ndarray:
        n = _sphere_count(self.r, spacing)
        return self.centre + self.r * fibonacci_sphere(n, _block(n, start, stop))

    def boundary_sample(self, spacing: float) -> BoundarySample:
        pts = self.boundary_block(spacing)
        idx = np.arange(len(pts))
        return BoundarySample(pts, (pts - self.centre) / self.r, {"boundary": idx, "all": idx})


@dataclass(frozen=True)
class Shell(Solid):
    """The spherical shell r0 < |x − c| < r1; spheres tagged ``outer`` (first) and
    ``inner`` (normals towards c: outward from D)."""

    cx: float = 0.0
    cy: float = 0.0
    cz: float = 0.0
    r0: float = 0.5
    r1: float = 1.0

    def __post_init__(self):
        _finite("shell", cx=self.cx, cy=self.cy, cz=self.cz, r0=self.r0, r1=self.r1)
        if not 0 < self.r0 < self.r1:
            raise ValueError(f"shell needs radii 0 < r0 < r1, got r0={self.r0}, r1={self.r1}")

    @property
    def centre(self) -> np.ndarray:
        return np.array([self.cx, self.cy, self.cz])

    @property
    def bounds(self) -> tuple[float, ...]:
        c, r = self.centre, self.r1
        return (*(c - r), *(c + r))

    @property
    def volume(self) -> float:
        return float(4.0 / 3.0 * np.pi * (self.r1**3 - self.r0**3))

    @property
    def surface_area(self) -> float:
        return float(4.0 * np.pi * (self.r1**2 + self.r0**2))

    def distance(self, points) -> np.ndarray:
        rr = np.linalg.norm(_points(points) - self.centre, axis=1)
        return np.minimum(rr - self.r0, self.r1 - rr)

    def project(self, points) -> np.ndarray:
        p = _points(points)
        rr = np.linalg.norm(p - self.centre, axis=1)
        inner = np.abs(rr - self.r0) < np.abs(self.r1 - rr)
        out = _onto_sphere(p, self.centre, self.r1)
        out[inner] = _onto_sphere(p[inner], self.centre, self.r0)
        return out

    def tags(self) -> tuple[str, ...]:
        return ("outer", "inner", "all")

    def boundary_count(self, spacing: float) -> int:
        return _sphere_count(self.r1, spacing) + _sphere_count(self.r0, spacing)

    def boundary_block(self, spacing: float, start: int = 0, stop: int | None = None
                       ) -> np.ndarray:
        n1, n0 = _sphere_count(self.r1, spacing), _sphere_count(self.r0, spacing)
        k = _block(n1 + n0, start, stop)
        outer, inner = k[k < n1], k[k >= n1] - n1
        return np.vstack([self.centre + self.r1 * fibonacci_sphere(n1, outer),
                          self.centre + self.r0 * fibonacci_sphere(n0, inner)])

    def boundary_sample(self, spacing: float) -> BoundarySample:
        pts = self.boundary_block(spacing)
        n1 = _sphere_count(self.r1, spacing)
        nrm = (pts - self.centre) / np.linalg.norm(pts - self.centre, axis=1)[:, None]
        nrm[n1:] *= -1.0
        idx = np.arange(len(pts))
        return BoundarySample(pts, nrm, {"outer": idx[:n1], "inner": idx[n1:], "all": idx})


# ---------------------------------------------------------------------------- cylinder


@dataclass(frozen=True)
class Cylinder(Solid):
    """The cylinder (x − cx)² + (y − cy)² < r², z0 < z < z1 (axis along z); boundary tags
    ``side``, ``z0``, ``z1``."""

    cx: float = 0.0
    cy: float = 0.0
    r: float = 1.0
    z0: float = 0.0
    z1: float = 1.0

    def __post_init__(self):
        _finite("cylinder", cx=self.cx, cy=self.cy, r=self.r, z0=self.z0, z1=self.z1)
        if not (self.r > 0 and self.z1 > self.z0):
            raise ValueError(f"cylinder has zero volume: it needs r > 0 and z0 < z1, got "
                             f"r={self.r}, z0={self.z0}, z1={self.z1}")

    @property
    def bounds(self) -> tuple[float, ...]:
        return (self.cx - self.r, self.cy - self.r, self.z0, self.cx + self.r,
                self.cy + self.r, self.z1)

    @property
    def volume(self) -> float:
        return float(np.pi * self.r**2 * (self.z1 - self.z0))

    @property
    def surface_area(self) -> float:
        return float(2.0 * np.pi * self.r * (self.r + self.z1 - self.z0))

    def _parts(self, p: np.ndarray):
        rho = np.hypot(p[:, 0] - self.cx, p[:, 1] - self.cy)
        return rho, self.r - rho, p[:, 2] - self.z0, self.z1 - p[:, 2]

    def distance(self, points) -> np.ndarray:
        p = _points(points)
        _, ds, db, dt = self._parts(p)
        inner = np.minimum(ds, np.minimum(db, dt))
        out_r = np.maximum(-ds, 0.0)
        out_z = np.maximum(np.maximum(-db, -dt), 0.0)
        return np.where(inner >= 0, inner, -np.hypot(out_r, out_z))

    def project(self, points) -> np.ndarray:
        p = _points(points).copy()
        rho = self._parts(p)[0]
        zc = np.clip(p[:, 2], self.z0, self.z1)
        safe = np.where(rho > 0, rho, 1.0)
        ux = np.where(rho > 0, (p[:, 0] - self.cx) / safe, 1.0)
        uy = np.where(rho > 0, (p[:, 1] - self.cy) / safe, 0.0)
        rc = np.minimum(rho, self.r)
        # the nearest of: the side (radius r, z clipped), the bottom, the top (ρ clipped)
        side = np.column_stack([self.cx + self.r * ux, self.cy + self.r * uy, zc])
        bottom = np.column_stack([self.cx + rc * ux, self.cy + rc * uy,
                                  np.full(len(p), self.z0)])
        top = bottom.copy()
        top[:, 2] = self.z1
        cand = np.stack([side, bottom, top])
        d = np.linalg.norm(cand - p[None], axis=2)
        return cand[np.argmin(d, axis=0), np.arange(len(p))]

    def tags(self) -> tuple[str, ...]:
        return ("side", "z0", "z1", "all")

    def boundary_sample(self, spacing: float) -> BoundarySample:
        s = _spacing(spacing)
        nphi = max(8, round(2.0 * np.pi * self.r / s))
        nz = max(1, round((self.z1 - self.z0) / s))
        phi = 2.0 * np.pi * np.arange(nphi) / nphi
        zz = self.z0 + (self.z1 - self.z0) * np.arange(nz + 1) / nz
        zz[-1] = self.z1
        pz, pp = np.meshgrid(zz, phi, indexing="ij")
        side = np.column_stack([self.cx + self.r * np.cos(pp.ravel()),
                                self.cy + self.r * np.sin(pp.ravel()), pz.ravel()])
        side_n = np.column_stack([np.cos(pp.ravel()), np.sin(pp.ravel()), np.zeros(pp.size)])
        # caps: a sunflower (Vogel) spiral inside r − s/2, clear of the rim rings
        rc = self.r - 0.5 * s
        m = max(1, round(np.pi * rc * rc / (s * s))) if rc > 0 else 0
        k = np.arange(m)
        rad = rc * np.sqrt((k + 0.5) / max(m, 1))
        cap = np.column_stack([self.cx + rad * np.cos(k * _GOLDEN),
                               self.cy + rad * np.sin(k * _GOLDEN)])
        bottom = np.column_stack([cap, np.full(m, self.z0)])
        top = np.column_stack([cap, np.full(m, self.z1)])
        pts = np.vstack([side, bottom, top])
        nrm = np.vstack([side_n, np.tile([0.0, 0.0, -1.0], (m, 1)),
                         np.tile([0.0, 0.0, 1.0], (m, 1))])
        ns = len(side)
        idx = np.arange(len(pts))
        return BoundarySample(pts, nrm, {"side": idx[:ns], "z0": idx[ns:ns + m],
                                         "z1": idx[ns + m:], "all": idx})


# ---------------------------------------------------------------------------- CSG


def _qmc_volume(inside, bounds, n: int = 1 << 20) -> float:
    from scipy.stats import qmc

    lo, hi = np.array(bounds[:3]), np.array(bounds[3:])
    u = qmc.Halton(d=3, scramble=False).random(n)
    return float(np.prod(hi - lo) * inside(lo + u * (hi - lo)).mean())


_TOL = 1e-9  # relative to the bounding box: a point this close to a part's surface is on it


class _Composite(Solid):
    def __init__(self, a: Solid, b: Solid, volume: float | None = None):
        for part in (a, b):
            if getattr(part, "dim", None) != 3:
                raise ValueError(f"a 3D composite needs 3D solids, got {type(part).__name__}")
        self.a, self.b = a, b
        self._volume = volume
        lo, hi = np.array(self.bounds[:3]), np.array(self.bounds[3:])
        self._tol = _TOL * float(np.max(hi - lo))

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
        sa, sb = self.a.boundary_sample(spacing), self.b.boundary_sample(spacing)
        ka, kb = self._keep(sa.points, sb.points)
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


class Union(_Composite):
    """A ∪ B. Boundary: ∂A outside B and ∂B outside A; tags merged by name."""

    @property
    def bounds(self) -> tuple[float, ...]:
        ba, bb = self.a.bounds, self.b.bounds
        return (*np.minimum(ba[:3], bb[:3]), *np.maximum(ba[3:], bb[3:]))

    def distance(self, points) -> np.ndarray:
        p = _points(points)
        return np.maximum(self.a.distance(p), self.b.distance(p))

    def project(self, points) -> np.ndarray:
        p = _points(points)
        pa, pb = self.a.project(p), self.b.project(p)
        return self._pick(p, [(pa, self.b.distance(pa) <= self._tol),
                              (pb, self.a.distance(pb) <= self._tol)])

    def tags(self) -> tuple[str, ...]:
        names = [t for t in (*self.a.tags(), *self.b.tags()) if t != "all"]
        return (*dict.fromkeys(names), "all")

    def boundary_sample(self, spacing: float) -> BoundarySample:
        sa, sb = self.a.boundary_sample(spacing), self.b.boundary_sample(spacing)
        ka, kb = self._keep(sa.points, sb.points)
        return _merge([(sa, ka, ""), (sb, kb, "")], flip=(False, False))

    def _keep(self, pa: np.ndarray, pb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        # a point on both surfaces is kept once, on ∂A
        return self.b.distance(pa) <= self._tol, self.a.distance(pb) < -self._tol


class Difference(_Composite):
    """A ∖ B. Boundary: ∂A outside B, and ∂B inside A (normals flipped, tags prefixed
    ``hole.``)."""

    @property
    def bounds(self) -> tuple[float, ...]:
        return self.a.bounds

    def distance(self, points) -> np.ndarray:
        p = _points(points)
        return np.minimum(self.a.distance(p), -self.b.distance(p))

    def project(self, points) -> np.ndarray:
        p = _points(points)
        pa, pb = self.a.project(p), self.b.project(p)
        return self._pick(p, [(pa, self.b.distance(pa) <= self._tol),
                              (pb, self.a.distance(pb) >= -self._tol)])

    def tags(self) -> tuple[str, ...]:
        names = [t for t in self.a.tags() if t != "all"]
        names += [f"hole.{t}" for t in self.b.tags() if t != "all"]
        return (*names, "all")

    def boundary_sample(self, spacing: float) -> BoundarySample:
        sa, sb = self.a.boundary_sample(spacing), self.b.boundary_sample(spacing)
        ka, kb = self._keep(sa.points, sb.points)
        return _merge([(sa, ka, ""), (sb, kb, "hole.")], flip=(False, True))

    def _keep(self, pa: np.ndarray, pb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        # strictly: a point of ∂B on ∂A (a hole touching the outside) is kept once, on ∂A
        return self.b.distance(pa) <= self._tol, self.a.distance(pb) > self._tol


def _merge(parts, flip) -> BoundarySample:
    pts, nrm, tags, offset = [], [], {}, 0
    for (s, keep, prefix), fl in zip(parts, flip):
        new = np.full(len(s.points), -1, dtype=np.int64)
        new[keep] = offset + np.arange(int(keep.sum()))
        pts.append(s.points[keep])
        nrm.append(-s.normals[keep] if fl else s.normals[keep])
        for name, idx in s.tags.items():
            if name == "all":
                continue
            mapped = new[idx]
            mapped = mapped[mapped >= 0]
            key = prefix + name
            tags[key] = np.concatenate([tags.get(key, np.empty(0, dtype=np.int64)), mapped])
        offset += int(keep.sum())
    points = np.vstack(pts)
    tags["all"] = np.arange(len(points))
    return BoundarySample(points, np.vstack(nrm), tags)
