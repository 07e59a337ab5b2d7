"""Quadrature over the disk (METHOD.md, paper eqs. 8–10; Abramowitz & Stegun §25.4).

(1 / (π h²)) ∫_{|x − c| < h} u(x) dx ≈ Σ_j B_j u(c + h ξ_j),   Σ_j B_j = 1.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np

__all__ = ["RULES", "CircleRule", "circle_rule"]

RULES = (7, 21)


@dataclass(frozen=True)
class CircleRule:
    """A quadrature rule on the unit disk.

    Attributes
    ----------
    points : ndarray, shape (n, 2)
        Nodes ξ_j in the unit disk (the centre first).
    weights : ndarray, shape (n,)
        Weights B_j, summing to 1 (the rule averages over the disk).
    degree : int
        Polynomials of total degree ≤ ``degree`` are integrated exactly.
    """

    points: np.ndarray
    weights: np.ndarray
    degree: int

    @property
    def radii(self) -> np.ndarray:
        """ρ_j = |ξ_j|."""
        return np.hypot(self.points[:, 0], self.points[:, 1])

    @property
    def rho_max(self) -> float:
        """The largest ρ_j: the shrink rule keeps h_i · ρ_max ≤ dist(x_i, ∂D)."""
        return float(self.radii.max())

    @property
    def n(self) -> int:
        return len(self.weights)

    def integrate(self, fun, center=(0.0, 0.0), h: float = 1.0) -> float:
        """∫ fun over the disk of radius ``h`` around ``center`` (fun takes x, y arrays)."""
        x = center[0] + h * self.points[:, 0]
        y = center[1] + h * self.points[:, 1]
        return float(np.pi * h**2 * np.dot(self.weights, fun(x, y)))


def _ring(radius: float, count: int, weight: float) -> tuple[np.ndarray, np.ndarray]:
    angles = 2.0 * np.pi * np.arange(count) / count
    pts = radius * np.column_stack([np.cos(angles), np.sin(angles)])
    return pts, np.full(count, weight)


@cache
def circle_rule(n: int) -> CircleRule:
    """The n-point circle rule of METHOD.md: ``n`` is 7 (degree 5) or 21 (degree 9).

    Raises
    ------
    ValueError
        If ``n`` is not one of :data:`RULES`.
    """
    if n == 7:
        ring, w = _ring(np.sqrt(2.0 / 3.0), 6, 1.0 / 8.0)
        pts = np.vstack([[0.0, 0.0], ring])
        wts = np.concatenate([[1.0 / 4.0], w])
        degree = 5
    elif n == 21:
        s6 = np.sqrt(6.0)
        r1, w1 = _ring(np.sqrt((6.0 - s6) / 10.0), 10, (16.0 + s6) / 360.0)
        r2, w2 = _ring(np.sqrt((6.0 + s6) / 10.0), 10, (16.0 - s6) / 360.0)
        pts = np.vstack([[0.0, 0.0], r1, r2])
        wts = np.concatenate([[1.0 / 9.0], w1, w2])
        degree = 9
    else:
        raise ValueError(f"quadrature must be one of {RULES} (points per circle), got {n!r}")
    pts.setflags(write=False)
    wts.setflags(write=False)
    return CircleRule(points=pts, weights=wts, degree=degree)
