"""Solids D ⊂ R³: box, ball, spherical shell and cylinder (their unions and differences,
``a | b`` and ``a - b``, and the tag rule are in :mod:`sphpetsc.geometry.solids_core`; the
specs ``box:…``, ``ball:…``, ``shell:…``, ``mesh:FILE`` in
:mod:`sphpetsc.geometry.solids_specs`).

They answer what the 2D :class:`sphpetsc.geometry.protocol.Domain` protocol asks, with the same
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
- ``boundary_tags()``, ``boundary_info(points)``: the tags and, at any points on ∂D, tag
  ids, corner tags and outward unit normals (analytic); ``boundary_sample(spacing)``: the
  boundary points with their normals and tags (``tags()`` lists the names with ``all``).

Tags: box ``x0 x1 y0 y1 z0 z1``; ball ``boundary``; shell ``inner outer``; cylinder
``side z0 z1``. Where tagged parts meet, the first in this order owns the point (a box
edge or corner belongs to its x face, else its y face; a cylinder's rims to ``side``),
the second is its corner tag, and its normal is the normalised sum of the parts' normals.

Boundary points are analytic: a lattice on each face of a box (edges and corners once,
on the face that owns them), a spherical Fibonacci lattice on a sphere (point k of n at
height 1 − (2k + 1)/n and longitude k times the golden angle: about equal areas, and any
block is computed from its indices alone).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sphpetsc.geometry.protocol import block_indices, check_finite, check_spacing, unit_rows
from sphpetsc.geometry.solids_core import (
    BoundarySample,
    Difference,
    Solid,
    Union,
    as_points,
    fibonacci_sphere,
)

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

_GOLDEN = np.pi * (3.0 - np.sqrt(5.0))  # the golden angle (the caps' sunflower)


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
        check_finite("box", x0=self.x0, y0=self.y0, z0=self.z0, x1=self.x1, y1=self.y1, z1=self.z1)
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
        p = as_points(points)
        inner = np.minimum((p - self.lo).min(axis=1), (self.hi - p).min(axis=1))
        out = np.maximum(np.maximum(self.lo - p, p - self.hi), 0.0)
        return np.where(inner >= 0.0, inner, -np.linalg.norm(out, axis=1))

    def project(self, points) -> np.ndarray:
        p = np.clip(as_points(points), self.lo, self.hi)
        # a point inside (or clipped onto the box) goes to its nearest face
        d = np.column_stack([p - self.lo, self.hi - p])  # (n, 6): x0 y0 z0 x1 y1 z1
        face = np.argmin(d, axis=1)
        axis, upper = face % 3, face >= 3
        rows = np.arange(len(p))
        p[rows, axis] = np.where(upper, self.hi[axis], self.lo[axis])
        return p

    def counts(self, spacing: float) -> tuple[int, int, int]:
        """Lattice segments along x, y, z for boundary points about ``spacing`` apart."""
        s = check_spacing(spacing)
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
        k = block_indices(sum(sizes), start, stop)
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

    #: Outward normals of the faces in tag order x0 x1 y0 y1 z0 z1.
    FACE_NORMALS = np.array([[-1.0, 0, 0], [1, 0, 0], [0, -1, 0], [0, 1, 0], [0, 0, -1],
                             [0, 0, 1]])

    def part_distances(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        p = as_points(points)
        gap = np.abs(np.column_stack([p - self.lo, p - self.hi])[:, [0, 3, 1, 4, 2, 5]])
        return gap, np.broadcast_to(self.FACE_NORMALS, (len(p), 6, 3))


# ---------------------------------------------------------------------------- ball, shell


def _sphere_count(r: float, spacing: float) -> int:
    # one point per spacing² of area (the interior spacing's cell face), at least 12
    return max(12, round(4.0 * np.pi * r * r / check_spacing(spacing) ** 2))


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
        check_finite("ball", cx=self.cx, cy=self.cy, cz=self.cz, r=self.r)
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
        return self.r - np.linalg.norm(as_points(points) - self.centre, axis=1)

    def project(self, points) -> np.ndarray:
        return _onto_sphere(as_points(points), self.centre, self.r)

    def tags(self) -> tuple[str, ...]:
        return ("boundary", "all")

    def part_distances(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        v = as_points(points) - self.centre
        return (np.abs(self.r - np.linalg.norm(v, axis=1))[:, None],
                unit_rows(v)[:, None, :])

    def boundary_count(self, spacing: float) -> int:
        return _sphere_count(self.r, spacing)

    def boundary_block(self, spacing: float, start: int = 0, stop: int | None = None
                       ) -> np.ndarray:
        n = _sphere_count(self.r, spacing)
        return self.centre + self.r * fibonacci_sphere(n, block_indices(n, start, stop))



@dataclass(frozen=True)
class Shell(Solid):
    """The spherical shell r0 < |x − c| < r1; spheres tagged ``inner`` (normals towards
    c: outward from D) and ``outer``; the boundary order has the outer sphere first."""

    cx: float = 0.0
    cy: float = 0.0
    cz: float = 0.0
    r0: float = 0.5
    r1: float = 1.0

    def __post_init__(self):
        check_finite("shell", cx=self.cx, cy=self.cy, cz=self.cz, r0=self.r0, r1=self.r1)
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
        rr = np.linalg.norm(as_points(points) - self.centre, axis=1)
        return np.minimum(rr - self.r0, self.r1 - rr)

    def project(self, points) -> np.ndarray:
        p = as_points(points)
        rr = np.linalg.norm(p - self.centre, axis=1)
        inner = np.abs(rr - self.r0) < np.abs(self.r1 - rr)
        out = _onto_sphere(p, self.centre, self.r1)
        out[inner] = _onto_sphere(p[inner], self.centre, self.r0)
        return out

    def tags(self) -> tuple[str, ...]:
        return ("inner", "outer", "all")

    def part_distances(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        v = as_points(points) - self.centre
        rr = np.linalg.norm(v, axis=1)
        u = unit_rows(v)
        return (np.column_stack([np.abs(rr - self.r0), np.abs(self.r1 - rr)]),
                np.stack([-u, u], axis=1))

    def boundary_count(self, spacing: float) -> int:
        return _sphere_count(self.r1, spacing) + _sphere_count(self.r0, spacing)

    def boundary_block(self, spacing: float, start: int = 0, stop: int | None = None
                       ) -> np.ndarray:
        n1, n0 = _sphere_count(self.r1, spacing), _sphere_count(self.r0, spacing)
        k = block_indices(n1 + n0, start, stop)
        outer, inner = k[k < n1], k[k >= n1] - n1
        return np.vstack([self.centre + self.r1 * fibonacci_sphere(n1, outer),
                          self.centre + self.r0 * fibonacci_sphere(n0, inner)])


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
        check_finite("cylinder", cx=self.cx, cy=self.cy, r=self.r, z0=self.z0, z1=self.z1)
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
        p = as_points(points)
        _, ds, db, dt = self._parts(p)
        inner = np.minimum(ds, np.minimum(db, dt))
        out_r = np.maximum(-ds, 0.0)
        out_z = np.maximum(np.maximum(-db, -dt), 0.0)
        return np.where(inner >= 0, inner, -np.hypot(out_r, out_z))

    def project(self, points) -> np.ndarray:
        p = as_points(points).copy()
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

    def part_distances(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        p = as_points(points)
        _, ds, db, dt = self._parts(p)
        radial = unit_rows(np.column_stack([p[:, 0] - self.cx, p[:, 1] - self.cy,
                                            np.zeros(len(p))]))
        nrm = np.stack([radial, np.broadcast_to([0.0, 0.0, -1.0], p.shape),
                        np.broadcast_to([0.0, 0.0, 1.0], p.shape)], axis=1)
        return np.abs(np.column_stack([ds, db, dt])), nrm

    def boundary_count(self, spacing: float) -> int:
        return len(self.boundary_block(spacing))

    def boundary_block(self, spacing: float, start: int = 0, stop: int | None = None
                       ) -> np.ndarray:
        s = check_spacing(spacing)
        nphi = max(8, round(2.0 * np.pi * self.r / s))
        nz = max(1, round((self.z1 - self.z0) / s))
        phi = 2.0 * np.pi * np.arange(nphi) / nphi
        zz = self.z0 + (self.z1 - self.z0) * np.arange(nz + 1) / nz
        zz[-1] = self.z1
        pz, pp = np.meshgrid(zz, phi, indexing="ij")
        side = np.column_stack([self.cx + self.r * np.cos(pp.ravel()),
                                self.cy + self.r * np.sin(pp.ravel()), pz.ravel()])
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
        return pts[block_indices(len(pts), start, stop)]
