"""Quadrature rules on the unit ball: the 3D analogue of the circle rules.

A rule averages over the ball: (1/|B_h|) ∫_{|x − c| < h} u dx ≈ Σ_j B_j u(c + h ξ_j), with
Σ_j B_j = 1, exact for polynomials of total degree ≤ ``degree``.

Why a product rule is exact
---------------------------
In spherical coordinates a monomial x^a y^b z^c of degree n is rⁿ times the restriction of
a degree-n polynomial to the unit sphere. A sphere rule exact to degree d integrates that
restriction exactly for every n ≤ d; the sphere mean vanishes for odd n and, for even n,
leaves a constant times rⁿ = t^{n/2} (t = r²). The ball mean of a radial g is
3 ∫₀¹ g r² dr = (3/2) ∫₀¹ g t^{1/2} dt, so the radii come from a Gauss rule in t for the
weight t^{1/2} exact for t⁰ … t^⌊d/2⌋. We take it Gauss–Radau with the fixed node t = 0:
the centre, a single point instead of a shell, whose term in a row is w(0)(u_i − u_i) = 0
for the per-node rules (and one extra value of the same fit for a per-particle fit). The
free nodes are then the Gauss nodes of the weight t · t^{1/2} = t^{3/2} (Gauss–Jacobi,
α = 0, β = 3/2 on [−1, 1]), and a Radau rule with 1 + r nodes is exact to t^{2r}.

Sphere rules (weights summing to 1, all positive, octahedrally symmetric, so every rule is
invariant under x → −x, under x ↔ y and under the other 46 symmetries of the cube):

======  ======  ========================================================================
points  degree  orbits
======  ======  ========================================================================
14      5       Lebedev: the 6 axis points (1/15), the 8 cube vertices (3/40)
38      9       Lebedev: axes (1/105), cube vertices (9/280), 24 points (p, q, 0) (1/35),
                p² = (1 − 1/√3)/2
78      13      ours: axes, two 24-point orbits (l, l, m), one (p, q, 0); derived by
                solving the 7 moment equations of the octahedral invariants of degree
                ≤ 13 (0, 4, 6, 8, 10, 12 twice) for 3 positions and 4 weights
                (:func:`derive_octahedral_rule`), all weights positive. Lebedev's 74-point
                rule of degree 13 has a negative weight; the 86-point one is degree 15.
======  ======  ========================================================================

Ball rules (:func:`ball_rule`): centre + shells,

======  ======  ===========================  =========
degree  shells  nodes                        ρ_max
======  ======  ===========================  =========
5       1       1 + 14 = **15**              0.8452
9       2       1 + 2 × 38 = **77**          0.9290
13      3       1 + 3 × 78 = **235**         0.9591
======  ======  ===========================  =========

(ρ_max is what the shrink rule h_i = min(h, dist(x_i, ∂D)/ρ_max) uses.) A product of
Gauss–Legendre in cos θ and equally spaced φ (:func:`product_sphere_rule`) is exact to any
degree; it needs 18, 50 and 98 points per shell for degrees 5, 9, 13.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from functools import cache
from math import prod

import numpy as np

from sphpetsc.discretisation.circle_rules import MeanRule, radial_rule

__all__ = [
    "BALL_DEGREES",
    "BallRule",
    "SphereRule",
    "ball_rule",
    "derive_octahedral_rule",
    "monomial_ball_mean",
    "monomial_sphere_mean",
    "product_sphere_rule",
    "sphere_rule",
]

#: The degrees :func:`ball_rule` provides with its tabulated sphere rules.
BALL_DEGREES = (5, 9, 13)


@dataclass(frozen=True)
class SphereRule:
    """A rule for the mean over the unit sphere S².

    Attributes
    ----------
    points : ndarray, shape (n, 3)
        Unit vectors.
    weights : ndarray, shape (n,)
        Positive weights summing to 1.
    degree : int
        Exact for polynomials of total degree ≤ ``degree`` restricted to S².
    """

    points: np.ndarray
    weights: np.ndarray
    degree: int

    @property
    def n(self) -> int:
        """The number of points."""
        return len(self.weights)


@dataclass(frozen=True)
class BallRule(MeanRule):
    """A rule for the mean over the unit ball (a :class:`MeanRule` with points (n, 3):
    centre first, then shell by shell, outwards; weights B_j > 0)."""


# ------------------------------------------------------------------------ exact means


def _double_factorial(n: int) -> int:
    return prod(range(n, 0, -2)) if n > 0 else 1


def monomial_sphere_mean(a: int, b: int, c: int) -> float:
    """The mean of x^a y^b z^c over the unit sphere: (a−1)!!(b−1)!!(c−1)!!/(a+b+c+1)!! for
    even a, b, c, else 0."""
    if a % 2 or b % 2 or c % 2:
        return 0.0
    num = _double_factorial(a - 1) * _double_factorial(b - 1) * _double_factorial(c - 1)
    return num / _double_factorial(a + b + c + 1)


def monomial_ball_mean(a: int, b: int, c: int) -> float:
    """The mean of x^a y^b z^c over the unit ball: the sphere mean × 3/(n + 3), n = a+b+c
    (the radial factor 3 ∫₀¹ rⁿ r² dr)."""
    return monomial_sphere_mean(a, b, c) * 3.0 / (a + b + c + 3)


# ------------------------------------------------------------------------ sphere rules


def _orbit(v: tuple[float, float, float]) -> np.ndarray:
    """All coordinate permutations and sign changes of ``v`` (one octahedral orbit), in a
    fixed (sorted) order."""
    pts = {tuple(s * x for s, x in zip(signs, p))
           for p in itertools.permutations(v) for signs in itertools.product((1, -1), repeat=3)}
    # -0.0 and 0.0 are the same point: normalise before sorting
    return np.array(sorted({tuple(x + 0.0 for x in p) for p in pts}))


def _orbit_points(kind: str, params: tuple[float, ...]) -> np.ndarray:
    """The octahedral orbits of Lebedev's notation: a1 (6 axis points), a2 (12 edge
    midpoints), a3 (8 cube vertices), b (l, l, m) (24), c (p, q, 0) (24)."""
    if kind == "a1":
        return _orbit((1.0, 0.0, 0.0))
    if kind == "a2":
        s = 1.0 / np.sqrt(2.0)
        return _orbit((s, s, 0.0))
    if kind == "a3":
        s = 1.0 / np.sqrt(3.0)
        return _orbit((s, s, s))
    if kind == "b":
        (l,) = params
        return _orbit((l, l, float(np.sqrt(1.0 - 2.0 * l * l))))
    if kind == "c":
        (p,) = params
        return _orbit((p, float(np.sqrt(1.0 - p * p)), 0.0))
    raise ValueError(f"unknown orbit kind {kind!r}")


_N_PARAMS = {"a1": 0, "a2": 0, "a3": 0, "b": 1, "c": 1}

# (kind, parameters, weight per point) of each sphere rule
_P38 = float(np.sqrt((1.0 - 1.0 / np.sqrt(3.0)) / 2.0))
_TABLES: dict[int, tuple[tuple[str, tuple[float, ...], float], ...]] = {
    5: (("a1", (), 1.0 / 15.0), ("a3", (), 3.0 / 40.0)),
    9: (("a1", (), 1.0 / 105.0), ("a3", (), 9.0 / 280.0), ("c", (_P38,), 1.0 / 35.0)),
    # derive_octahedral_rule(13, ("a1", "b", "b", "c")); residual 2e-16 in double
    13: (("a1", (), 0.01386659210450226),
         ("b", (0.28664014676650434,), 0.013050931862591656),
         ("b", (0.6599050016563922,), 0.013206423223080967),
         ("c", (0.5394900987058602,), 0.011942663554868454)),
}


def _rule_from_orbits(orbits, degree: int) -> SphereRule:
    pts, wts = [], []
    for kind, params, w in orbits:
        o = _orbit_points(kind, params)
        pts.append(o)
        wts.append(np.full(len(o), w))
    points, weights = np.vstack(pts), np.concatenate(wts)
    points.setflags(write=False)
    weights.setflags(write=False)
    return SphereRule(points, weights, degree)


@cache
def sphere_rule(degree: int) -> SphereRule:
    """The tabulated octahedral sphere rule of degree 5 (14 points), 9 (38) or 13 (78).

    Raises
    ------
    ValueError
        For another degree (use :func:`product_sphere_rule`).
    """
    if degree not in _TABLES:
        raise ValueError(f"sphere_rule: degree must be one of {sorted(_TABLES)}, got "
                         f"{degree!r} (product_sphere_rule takes any degree)")
    return _rule_from_orbits(_TABLES[degree], degree)


@cache
def product_sphere_rule(degree: int) -> SphereRule:
    """Gauss–Legendre in cos θ (⌈(degree + 1)/2⌉ nodes) × ``degree + 1`` equally spaced φ:
    exact to ``degree`` on S² (each φ-frequency ≤ degree averages out, the remaining
    polynomial in cos θ has degree ≤ degree)."""
    if isinstance(degree, bool) or not isinstance(degree, (int, np.integer)) or degree < 1:
        raise ValueError(f"product_sphere_rule: degree must be an integer ≥ 1, got {degree!r}")
    nt = (degree + 2) // 2
    x, w = np.polynomial.legendre.leggauss(nt)
    nphi = degree + 1
    phi = 2.0 * np.pi * np.arange(nphi) / nphi
    ct, ph = np.meshgrid(x, phi, indexing="ij")
    st = np.sqrt(1.0 - ct**2)
    points = np.column_stack([(st * np.cos(ph)).ravel(), (st * np.sin(ph)).ravel(), ct.ravel()])
    weights = np.repeat(w / 2.0, nphi) / nphi
    points.setflags(write=False)
    weights.setflags(write=False)
    return SphereRule(points, weights, int(degree))


def derive_octahedral_rule(degree: int, kinds: tuple[str, ...], tries: int = 400,
                           seed: int = 0) -> tuple[SphereRule, list[float]]:
    """Solve for an octahedrally symmetric sphere rule with the orbits ``kinds``.

    The unknowns are each orbit's position parameter (``b``: l, ``c``: p) and weight; the
    equations are the sphere means of every monomial x^a y^b z^c (a ≥ b ≥ c even, degree
    ≤ ``degree``), which for such a rule are all the conditions (odd monomials vanish by
    symmetry, permuted ones repeat). Random starts, Levenberg–Marquardt (scipy); the first
    solution with positive weights, distinct points and residual < 1e-13 is returned.

    Returns
    -------
    (SphereRule, list of float)
        The rule and the solution vector (per orbit: parameters, then its weight).

    Raises
    ------
    ValueError
        If no start converged to an admissible rule.
    """
    from scipy.optimize import least_squares

    mons = [(a, b, n - a - b) for n in range(0, degree + 1, 2) for a in range(0, n + 1, 2)
            for b in range(0, n - a + 1, 2) if a >= b >= n - a - b]
    exact = np.array([monomial_sphere_mean(*m) for m in mons])

    def unpack(x):
        orbits, i = [], 0
        for k in kinds:
            par = tuple(float(v) for v in x[i:i + _N_PARAMS[k]])
            i += _N_PARAMS[k]
            orbits.append((k, par, float(x[i])))
            i += 1
        return orbits

    def residual(x):
        pts, wts = [], []
        for k, par, w in unpack(x):
            if (k == "b" and 2 * par[0] ** 2 > 1) or (k == "c" and abs(par[0]) > 1):
                return np.full(len(mons), 1e3)  # outside the admissible range
            o = _orbit_points(k, par)
            pts.append(o)
            wts.append(np.full(len(o), w))
        p, w = np.vstack(pts), np.concatenate(wts)
        return np.array([w @ (p[:, 0] ** a * p[:, 1] ** b * p[:, 2] ** c)
                         for a, b, c in mons]) - exact

    rng = np.random.default_rng(seed)
    for _ in range(tries):
        x0 = []
        for k in kinds:
            x0 += [*list(rng.uniform(0.05, 0.7, _N_PARAMS[k])), rng.uniform(0.0, 0.05)]
        sol = least_squares(residual, x0, xtol=1e-15, ftol=1e-15, gtol=1e-15)
        if np.abs(residual(sol.x)).max() > 1e-13:
            continue
        rule = _rule_from_orbits(unpack(sol.x), degree)
        distinct = len(np.unique(np.round(rule.points, 10), axis=0)) == rule.n
        if rule.weights.min() > 0 and distinct:
            return rule, [float(v) for v in sol.x]
    raise ValueError(f"derive_octahedral_rule: no admissible rule of degree {degree} with "
                     f"orbits {kinds} from {tries} starts")


# ------------------------------------------------------------------------ ball rules


@cache
def ball_rule(degree: int, sphere: str = "octahedral") -> BallRule:
    """The ball rule exact to ``degree``: the centre and ⌈⌊degree/2⌋/2⌉ shells.

    Parameters
    ----------
    degree : int
        5, 9 or 13 with the tabulated sphere rules; any degree ≥ 1 with
        ``sphere="product"``.
    sphere : {'octahedral', 'product'}
        The sphere rule on each shell: :func:`sphere_rule` (14, 38, 78 points) or
        :func:`product_sphere_rule`.

    Returns
    -------
    BallRule
        Centre first, then shell by shell outwards.

    Examples
    --------
    >>> [ball_rule(d).n for d in (5, 9, 13)]
    [15, 77, 235]
    """
    if isinstance(degree, bool) or not isinstance(degree, (int, np.integer)) or degree < 1:
        raise ValueError(f"ball_rule: degree must be an integer ≥ 1, got {degree!r}")
    if sphere == "octahedral":
        if degree not in _TABLES:
            raise ValueError(f"ball_rule: degree must be one of {list(BALL_DEGREES)} with the "
                             f"octahedral sphere rules, got {degree!r}; use sphere='product'")
        srule = sphere_rule(degree)
    elif sphere == "product":
        srule = product_sphere_rule(degree)
    else:
        raise ValueError(f"ball_rule: sphere must be 'octahedral' or 'product', got {sphere!r}")
    powers = degree // 2  # t⁰ … t^⌊d/2⌋ must be exact
    t, wt = radial_rule((powers + 1) // 2, True, 3)  # Radau, 1 + r nodes: exact to t^(2r)
    pts = [np.zeros((1, 3))]
    wts = [np.array([wt[0]])]
    for tk, wk in zip(t[1:], wt[1:]):
        pts.append(float(np.sqrt(tk)) * srule.points)
        wts.append(wk * srule.weights)
    points, weights = np.vstack(pts), np.concatenate(wts)
    points.setflags(write=False)
    weights.setflags(write=False)
    return BallRule(points, weights, int(degree))
