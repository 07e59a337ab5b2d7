"""The analytic 2D shapes: the rectangle (and the unit square), the disk and the annulus,
with exact boundaries, tags and normals; each can become a
:class:`~sphpetsc.geometry.polygon.Polygon` for set operations.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sphpetsc.geometry.polygon import Polygon
from sphpetsc.geometry.protocol import (
    BoundaryInfo,
    block_indices,
    check_finite,
    check_spacing,
    unit_rows,
    vertex_tolerance,
)

__all__ = ["Annulus", "Disk", "Rectangle", "UnitSquare"]


def _points(points: np.ndarray) -> np.ndarray:
    return np.asarray(points, dtype=float).reshape(-1, 2)


@dataclass(frozen=True)
class Rectangle:
    """The axis-aligned rectangle [x0, x1] × [y0, y1]."""

    x0: float = 0.0
    y0: float = 0.0
    x1: float = 1.0
    y1: float = 1.0

    def __post_init__(self):
        vals = (self.x0, self.y0, self.x1, self.y1)
        if not all(np.isfinite(v) for v in vals) or not (self.x1 > self.x0 and self.y1 > self.y0):
            raise ValueError(
                f"rectangle needs finite x0 < x1 and y0 < y1, got x0={self.x0}, x1={self.x1}, "
                f"y0={self.y0}, y1={self.y1}"
            )

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        return (self.x0, self.y0, self.x1, self.y1)

    @property
    def width(self) -> float:
        return self.x1 - self.x0

    @property
    def height(self) -> float:
        return self.y1 - self.y0

    @property
    def area(self) -> float:
        return self.width * self.height

    @property
    def perimeter(self) -> float:
        return 2.0 * (self.width + self.height)

    def distance(self, points: np.ndarray) -> np.ndarray:
        p = np.asarray(points, dtype=float)
        x, y = p[:, 0], p[:, 1]
        inside = np.minimum.reduce([x - self.x0, self.x1 - x, y - self.y0, self.y1 - y])
        # outside: Euclidean distance to the box, negated
        dx = np.maximum.reduce([self.x0 - x, np.zeros_like(x), x - self.x1])
        dy = np.maximum.reduce([self.y0 - y, np.zeros_like(y), y - self.y1])
        return np.where(inside >= 0.0, inside, -np.hypot(dx, dy))

    def project(self, points: np.ndarray) -> np.ndarray:
        p = np.array(points, dtype=float)
        x = np.clip(p[:, 0], self.x0, self.x1)
        y = np.clip(p[:, 1], self.y0, self.y1)
        d = np.column_stack([x - self.x0, self.x1 - x, y - self.y0, self.y1 - y])
        side = np.argmin(d, axis=1)
        x = np.select([side == 0, side == 1], [self.x0, self.x1], x)
        y = np.select([side == 2, side == 3], [self.y0, self.y1], y)
        return np.column_stack([x, y])

    #: Tag names; the sides in boundary order (bottom, right, top, left) have ids 2, 1, 3, 0.
    TAGS = ("left", "right", "bottom", "top")
    _NORMALS = np.array([[-1.0, 0.0], [1.0, 0.0], [0.0, -1.0], [0.0, 1.0]])

    def boundary_tags(self) -> tuple[str, ...]:
        return self.TAGS

    def boundary_info(self, points: np.ndarray) -> BoundaryInfo:
        """Tags and normals of points on the sides (corner rule: :func:`boundary_info`)."""
        p = _points(points)
        x, y = p[:, 0], p[:, 1]
        tol = vertex_tolerance(self)
        sx = np.where(np.abs(x - self.x0) <= np.abs(self.x1 - x), 0, 1)  # left / right
        dx = np.minimum(np.abs(x - self.x0), np.abs(self.x1 - x))
        sy = np.where(np.abs(y - self.y0) <= np.abs(self.y1 - y), 2, 3)  # bottom / top
        dy = np.minimum(np.abs(y - self.y0), np.abs(self.y1 - y))
        side = np.where(dx <= dy, sx, sy)
        normals = self._NORMALS[side]
        corner = np.full(len(p), -1, dtype=np.int16)
        at = (dx <= tol) & (dy <= tol)
        if at.any():
            # counter-clockwise, the side leaving each corner: (x0, y0) bottom, (x1, y0)
            # right, (x1, y1) top, (x0, y1) left; the arriving one is the corner tag
            leave = np.where(sx == 0, np.where(sy == 2, 2, 0), np.where(sy == 2, 1, 3))
            arrive = np.where(sx == 0, np.where(sy == 2, 0, 3), np.where(sy == 2, 2, 1))
            side = np.where(at, leave, side)
            corner[at] = arrive[at]
            normals = np.where(at[:, None], unit_rows(self._NORMALS[sx] + self._NORMALS[sy]),
                               normals)
        return BoundaryInfo(side.astype(np.int16), corner, normals)

    def side_counts(self, spacing: float) -> tuple[int, int]:
        """Segments along x and along y for boundary particles about ``spacing`` apart."""
        return max(1, round(self.width / spacing)), max(1, round(self.height / spacing))

    def boundary_points(self, spacing: float) -> np.ndarray:
        return self.boundary_block(spacing)

    def boundary_count(self, spacing: float) -> int:
        nx, ny = self.side_counts(check_spacing(spacing))
        return 2 * (nx + ny)

    def boundary_block(self, spacing: float, start: int = 0, stop: int | None = None
                       ) -> np.ndarray:
        nx, ny = self.side_counts(check_spacing(spacing))
        return self.boundary_points_counts(nx, ny, start, stop)

    def boundary_points_counts(self, nx: int, ny: int, start: int = 0,
                               stop: int | None = None) -> np.ndarray:
        """Boundary particles with ``nx`` segments along x and ``ny`` along y, counter-clockwise
        from (x0, y0); 2 (nx + ny) points, or just the points [start, stop) of them."""
        k = block_indices(2 * (nx + ny), start, stop)
        ends = np.cumsum([nx, ny, nx, ny])
        side = np.searchsorted(ends, k, side="right")
        t = (k - (ends - [nx, ny, nx, ny])[side]) / np.array([nx, ny, nx, ny])[side]
        w, hgt = self.width, self.height
        x = np.select([side == 0, side == 1, side == 2],
                      [self.x0 + w * t, self.x1, self.x1 - w * t], self.x0)
        y = np.select([side == 0, side == 1, side == 2],
                      [self.y0, self.y0 + hgt * t, self.y1], self.y1 - hgt * t)
        return np.column_stack([x, y])

    def to_polygon(self) -> Polygon:
        """The rectangle as a :class:`~sphpetsc.geometry.polygon.Polygon` (for composition)."""
        return Polygon([(self.x0, self.y0), (self.x1, self.y0), (self.x1, self.y1),
                        (self.x0, self.y1)])


def UnitSquare() -> Rectangle:
    """The unit square [0, 1]², the paper's domain."""
    return Rectangle(0.0, 0.0, 1.0, 1.0)


def _circle_count(r: float, spacing: float) -> int:
    return max(8, round(2.0 * np.pi * r / check_spacing(spacing)))


def _circle_points(cx: float, cy: float, r: float, spacing: float, clockwise: bool = False,
                   start: int = 0, stop: int | None = None) -> np.ndarray:
    """Points on a circle at equal arc length about ``spacing`` apart (at least 8), or the
    points [start, stop) of them."""
    n = _circle_count(r, spacing)
    t = 2.0 * np.pi * block_indices(n, start, stop) / n
    if clockwise:
        t = -t
    return np.column_stack([cx + r * np.cos(t), cy + r * np.sin(t)])


def _onto_circle(p: np.ndarray, cx: float, cy: float, r: float) -> np.ndarray:
    v = p - (cx, cy)
    rr = np.hypot(v[:, 0], v[:, 1])
    safe = np.where(rr > 0.0, rr, 1.0)
    u = np.where((rr > 0.0)[:, None], v / safe[:, None], np.array([1.0, 0.0]))
    return np.array([cx, cy]) + r * u


@dataclass(frozen=True)
class Disk:
    """The disk |x − c| < r, with its exact circular boundary."""

    cx: float = 0.0
    cy: float = 0.0
    r: float = 1.0

    def __post_init__(self):
        check_finite("disk", cx=self.cx, cy=self.cy, r=self.r)
        if not self.r > 0:
            raise ValueError(f"disk needs a radius r > 0, got r={self.r}")

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        return (self.cx - self.r, self.cy - self.r, self.cx + self.r, self.cy + self.r)

    @property
    def area(self) -> float:
        return float(np.pi * self.r**2)

    @property
    def perimeter(self) -> float:
        return float(2.0 * np.pi * self.r)

    def distance(self, points: np.ndarray) -> np.ndarray:
        p = _points(points)
        return self.r - np.hypot(p[:, 0] - self.cx, p[:, 1] - self.cy)

    def project(self, points: np.ndarray) -> np.ndarray:
        return _onto_circle(_points(points), self.cx, self.cy, self.r)

    def boundary_points(self, spacing: float) -> np.ndarray:
        return _circle_points(self.cx, self.cy, self.r, spacing)

    def boundary_tags(self) -> tuple[str, ...]:
        return ("boundary",)

    def boundary_info(self, points: np.ndarray) -> BoundaryInfo:
        """Tag 0 (``boundary``) and the radial normal (x − c)/|x − c|."""
        p = _points(points)
        return BoundaryInfo(np.zeros(len(p), dtype=np.int16),
                            np.full(len(p), -1, dtype=np.int16),
                            unit_rows(p - (self.cx, self.cy)))

    def boundary_count(self, spacing: float) -> int:
        return _circle_count(self.r, spacing)

    def boundary_block(self, spacing: float, start: int = 0, stop: int | None = None
                       ) -> np.ndarray:
        return _circle_points(self.cx, self.cy, self.r, spacing, start=start, stop=stop)

    def to_polygon(self, n: int = 256) -> Polygon:
        """The disk as a polygon of ``n`` vertices (for composition with a Polygon)."""
        return Polygon(_circle_points(self.cx, self.cy, self.r, 2 * np.pi * self.r / n))


@dataclass(frozen=True)
class Annulus:
    """The ring r0 < |x − c| < r1, with its two exact circles (outer first)."""

    cx: float = 0.0
    cy: float = 0.0
    r0: float = 0.5
    r1: float = 1.0

    def __post_init__(self):
        check_finite("annulus", cx=self.cx, cy=self.cy, r0=self.r0, r1=self.r1)
        if not 0 < self.r0 < self.r1:
            raise ValueError(f"annulus needs radii 0 < r0 < r1, got r0={self.r0}, r1={self.r1}")

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        return (self.cx - self.r1, self.cy - self.r1, self.cx + self.r1, self.cy + self.r1)

    @property
    def area(self) -> float:
        return float(np.pi * (self.r1**2 - self.r0**2))

    @property
    def perimeter(self) -> float:
        return float(2.0 * np.pi * (self.r0 + self.r1))

    def distance(self, points: np.ndarray) -> np.ndarray:
        p = _points(points)
        rr = np.hypot(p[:, 0] - self.cx, p[:, 1] - self.cy)
        return np.minimum(rr - self.r0, self.r1 - rr)

    def project(self, points: np.ndarray) -> np.ndarray:
        p = _points(points)
        rr = np.hypot(p[:, 0] - self.cx, p[:, 1] - self.cy)
        inner = np.abs(rr - self.r0) < np.abs(self.r1 - rr)
        out = _onto_circle(p, self.cx, self.cy, self.r1)
        out[inner] = _onto_circle(p[inner], self.cx, self.cy, self.r0)
        return out

    def boundary_points(self, spacing: float) -> np.ndarray:
        return self.boundary_block(spacing)

    def boundary_tags(self) -> tuple[str, ...]:
        return ("inner", "outer")

    def boundary_info(self, points: np.ndarray) -> BoundaryInfo:
        """``inner`` (0) or ``outer`` (1) by the nearer circle (as :meth:`project`); the
        normal is radial, pointing towards the centre on the inner circle."""
        p = _points(points)
        rr = np.hypot(p[:, 0] - self.cx, p[:, 1] - self.cy)
        inner = np.abs(rr - self.r0) < np.abs(self.r1 - rr)
        radial = unit_rows(p - (self.cx, self.cy))
        return BoundaryInfo(np.where(inner, 0, 1).astype(np.int16),
                            np.full(len(p), -1, dtype=np.int16),
                            np.where(inner[:, None], -radial, radial))

    def boundary_count(self, spacing: float) -> int:
        return _circle_count(self.r1, spacing) + _circle_count(self.r0, spacing)

    def boundary_block(self, spacing: float, start: int = 0, stop: int | None = None
                       ) -> np.ndarray:
        """The outer circle's points, then the inner one's (clockwise)."""
        n1 = _circle_count(self.r1, spacing)
        lo = start
        hi = start + len(block_indices(self.boundary_count(spacing), start, stop))
        return np.vstack([
            _circle_points(self.cx, self.cy, self.r1, spacing, start=min(lo, n1),
                           stop=min(hi, n1)),
            _circle_points(self.cx, self.cy, self.r0, spacing, clockwise=True,
                           start=max(lo - n1, 0), stop=max(hi - n1, 0))])

    def to_polygon(self, n: int = 256) -> Polygon:
        """The annulus as a polygon of ``n`` vertices per circle (for composition)."""
        return Polygon(_circle_points(self.cx, self.cy, self.r1, 2 * np.pi * self.r1 / n),
                       [_circle_points(self.cx, self.cy, self.r0, 2 * np.pi * self.r0 / n)])
