"""Quadrature over the disk (METHOD.md, paper eqs. 8–10; Abramowitz & Stegun §25.4).

(1 / (π h²)) ∫_{|x − c| < h} u(x) dx ≈ Σ_j B_j u(c + h ξ_j),   Σ_j B_j = 1.

Rules, keyed by their point count (:data:`RULES`):

=====  ======  =================================================================
n      degree  nodes
=====  ======  =================================================================
7      5       the paper's: centre + 6 on one ring (A & S 25.4.61)
21     9       the paper's: centre + 2 rings of 10 (A & S 25.4.62)
43     13      ours: centre + 3 rings of 14, Gauss–Radau in t = ρ² (:func:`polar_rule`)
56     13      ours: 4 rings of 14, Gauss–Legendre in t = ρ² (:func:`polar_rule`)
=====  ======  =================================================================

Polar product rules (:func:`polar_rule`, any degree d). In polar coordinates a monomial
x^a y^b of degree n = a + b is ρⁿ times a trigonometric polynomial of frequencies ≤ n with
the parity of n. A ring of m ≥ d + 1 equally spaced angles averages every frequency
1 … d to zero, so only the angular mean survives, which is nonzero only for even n and
then a multiple of ρⁿ = tⁿᐟ² (t = ρ²). The measure ρ dρ is dt/2, so the radii come from a
Gauss rule in t on [0, 1] exact for t⁰ … t^⌊d/2⌋: Gauss–Legendre (no centre), or
Gauss–Radau with the node t = 0 (the centre, one point instead of a ring: the free nodes
are the Gauss nodes of the measure t dt). Degree 13: 4 rings of 14 (56 points) or the
centre and 3 rings of 14 (43 points, against 112 for 8 Gauss–Legendre radii in ρ). Every
ring is symmetric under x → −x and y → −y (the angles kπ/7 contain 0 and π).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np
from scipy.special import roots_jacobi

__all__ = ["RULES", "CircleRule", "MeanRule", "circle_rule", "polar_rule", "radial_rule"]

#: The circle rules by point count (7 and 21 are the paper's).
RULES = (7, 21, 43, 56)


#: |B| of the unit ball in 2 and 3 dimensions (a rule averages; :meth:`MeanRule.integrate`
#: multiplies by the ball's measure).
_UNIT_BALL = {2: np.pi, 3: 4.0 / 3.0 * np.pi}


@dataclass(frozen=True)
class MeanRule:
    """A rule for the mean over the unit ball of R^d (d = 2: a disk, the circle rules; d =
    3: :class:`~sphpetsc.discretisation.ball_rules.BallRule`).

    Attributes
    ----------
    points : ndarray, shape (n, d)
        Nodes ξ_j in the unit ball (the centre first, if the rule has it).
    weights : ndarray, shape (n,)
        Weights B_j, summing to 1 (the rule averages over the ball).
    degree : int
        Polynomials of total degree ≤ ``degree`` are averaged exactly.
    """

    points: np.ndarray
    weights: np.ndarray
    degree: int

    @property
    def radii(self) -> np.ndarray:
        """ρ_j = |ξ_j|."""
        return np.linalg.norm(self.points, axis=1)

    @property
    def rho_max(self) -> float:
        """The largest ρ_j: the shrink rule keeps h_i · ρ_max ≤ dist(x_i, ∂D)."""
        return float(self.radii.max())

    @property
    def n(self) -> int:
        """The number of nodes."""
        return len(self.weights)

    def integrate(self, fun, center=None, h: float = 1.0) -> float:
        """∫ ``fun`` over the ball of radius ``h`` around ``center`` (default the origin;
        ``fun`` takes one array per coordinate: x, y or x, y, z)."""
        d = self.points.shape[1]
        c = np.zeros(d) if center is None else np.asarray(center, dtype=float)
        p = c + h * self.points
        return float(_UNIT_BALL[d] * h**d * np.dot(self.weights, fun(*p.T)))


@dataclass(frozen=True)
class CircleRule(MeanRule):
    """A quadrature rule on the unit disk (a :class:`MeanRule` with points (n, 2))."""

    @property
    def radii(self) -> np.ndarray:
        """ρ_j = |ξ_j| (``hypot``, as every pinned 2D result has them)."""
        return np.hypot(self.points[:, 0], self.points[:, 1])


def _ring(radius: float, count: int, weight: float) -> tuple[np.ndarray, np.ndarray]:
    angles = 2.0 * np.pi * np.arange(count) / count
    pts = radius * np.column_stack([np.cos(angles), np.sin(angles)])
    return pts, np.full(count, weight)


def radial_rule(count: int, centre: bool, dim: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """Nodes t and weights (summing to 1) of a Gauss rule in t = ρ² for the mean over the
    unit ball of R^dim of a function of ρ², (dim/2) ∫₀¹ g(t) t^(dim/2 − 1) dt.

    ``centre``: Gauss–Radau with the node t = 0 (the centre) and ``count`` free nodes, the
    Gauss nodes of the weight t^(dim/2) (Gauss–Jacobi α = 0, β = dim/2 on [−1, 1]); a rule
    of 1 + r nodes is exact to t^(2r). Otherwise (2D only) Gauss–Legendre with ``count``
    nodes, exact to t^(2 count − 1).
    """
    if centre:
        x = roots_jacobi(count, 0.0, dim / 2.0)[0] if count else np.empty(0)
        t = np.r_[0.0, (x + 1.0) / 2.0]
    elif dim == 2:
        x, _ = np.polynomial.legendre.leggauss(count)
        t = (x + 1.0) / 2.0
    else:
        raise ValueError(f"radial_rule: without the centre only in 2D, got dim={dim}")
    # the weights from the moment conditions Σ w t^k = dim/(2k + dim) (1/(k + 1) in 2D),
    # k < len(t): exact on the polynomials the nodes were chosen for (a small,
    # well-conditioned Vandermonde system)
    vand = np.vander(t, len(t), increasing=True).T
    w = np.linalg.solve(vand, dim / (2.0 * np.arange(len(t)) + dim))
    return t, w


@cache
def polar_rule(degree: int, centre: bool = False) -> CircleRule:
    """A polar product rule on the unit disk exact for polynomials of total degree ``degree``.

    ``degree + 1`` equally spaced angles (from 0) on rings whose radii ρ = √t come from a
    Gauss rule in t = ρ² (the measure ρ dρ = dt/2) exact for t⁰ … t^⌊degree/2⌋:
    Gauss–Legendre, or with ``centre`` Gauss–Radau with the centre as its fixed node (one
    point replaces a ring). See the module docstring for why this is exact.

    Parameters
    ----------
    degree : int
        Total degree to integrate exactly (≥ 1).
    centre : bool
        Use the centre as a node (Gauss–Radau): 1 + r·(degree + 1) points instead of
        r'·(degree + 1).

    Returns
    -------
    CircleRule
        Centre first (if used), then ring by ring, outwards.
    """
    if isinstance(degree, bool) or not isinstance(degree, (int, np.integer)) or degree < 1:
        raise ValueError(f"polar_rule: degree must be an integer ≥ 1, got {degree!r}")
    powers = degree // 2 + 1  # t⁰ … t^⌊d/2⌋
    if centre:
        free = powers // 2  # Radau with 1 + r nodes is exact to t^(2r)
        t, wt = radial_rule(free, True)
    else:
        t, wt = radial_rule((powers + 1) // 2, False)  # Gauss: r nodes, to t^(2r − 1)
    m = degree + 1
    pts, wts = [], []
    for tk, wk in zip(t, wt):
        if tk == 0.0:
            pts.append(np.zeros((1, 2)))
            wts.append(np.array([wk]))
        else:
            p, w = _ring(float(np.sqrt(tk)), m, wk / m)
            pts.append(p)
            wts.append(w)
    points = np.vstack(pts)
    weights = np.concatenate(wts)
    points.setflags(write=False)
    weights.setflags(write=False)
    return CircleRule(points=points, weights=weights, degree=int(degree))


@cache
def circle_rule(n: int) -> CircleRule:
    """The n-point circle rule: ``n`` is 7 (degree 5) or 21 (degree 9), the paper's rules of
    METHOD.md, or 43 or 56 (degree 13, :func:`polar_rule`).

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
    elif n == 43:
        return polar_rule(13, centre=True)
    elif n == 56:
        return polar_rule(13, centre=False)
    else:
        raise ValueError(f"quadrature must be one of {RULES} (points per circle), got {n!r}")
    pts.setflags(write=False)
    wts.setflags(write=False)
    return CircleRule(points=pts, weights=wts, degree=degree)
