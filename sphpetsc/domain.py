"""Domains D ⊂ R²: what the method needs to know about the region.

The assembly uses only the :class:`Domain` protocol (inside test, distance to ∂D,
projection onto ∂D, boundary sampling), so a new shape (polygons, later) is a new class,
not a change to the stencil code.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

__all__ = ["Domain", "Rectangle", "UnitSquare"]


@runtime_checkable
class Domain(Protocol):
    """What the method asks of a domain. All methods take points of shape (n, 2)."""

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) of a box that contains D."""

    @property
    def area(self) -> float:
        """|D|."""

    @property
    def perimeter(self) -> float:
        """Length of ∂D."""

    def distance(self, points: np.ndarray) -> np.ndarray:
        """Signed distance to ∂D: positive inside, zero on ∂D, negative outside."""

    def project(self, points: np.ndarray) -> np.ndarray:
        """The nearest point of ∂D to each point."""

    def boundary_points(self, spacing: float) -> np.ndarray:
        """Points along ∂D about ``spacing`` apart (corners included), in a fixed order."""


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

    def side_counts(self, spacing: float) -> tuple[int, int]:
        """Segments along x and along y for boundary particles about ``spacing`` apart."""
        return max(1, round(self.width / spacing)), max(1, round(self.height / spacing))

    def boundary_points(self, spacing: float) -> np.ndarray:
        if not (spacing > 0 and np.isfinite(spacing)):
            raise ValueError(f"boundary spacing must be positive, got {spacing!r}")
        nx, ny = self.side_counts(spacing)
        return self.boundary_points_counts(nx, ny)

    def boundary_points_counts(self, nx: int, ny: int) -> np.ndarray:
        """Boundary particles with ``nx`` segments along x and ``ny`` along y, counter-clockwise
        from (x0, y0); 2 (nx + ny) points."""
        tx = np.arange(nx) / nx
        ty = np.arange(ny) / ny
        w, hgt = self.width, self.height
        bottom = np.column_stack([self.x0 + w * tx, np.full(nx, self.y0)])
        right = np.column_stack([np.full(ny, self.x1), self.y0 + hgt * ty])
        top = np.column_stack([self.x1 - w * tx, np.full(nx, self.y1)])
        left = np.column_stack([np.full(ny, self.x0), self.y1 - hgt * ty])
        return np.vstack([bottom, right, top, left])


def UnitSquare() -> Rectangle:
    """The unit square [0, 1]², the paper's domain."""
    return Rectangle(0.0, 0.0, 1.0, 1.0)
