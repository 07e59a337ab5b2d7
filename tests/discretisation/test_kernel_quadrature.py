"""The kernel of METHOD.md (paper eq. 3), the kernel family of the stencil, and the circle
quadrature rules (paper eqs. 8–10, and the degree-13 polar rules)."""

from __future__ import annotations

from fractions import Fraction
from math import comb, gamma

import numpy as np
import pytest
from scipy import integrate

from sphpetsc.discretisation.circle_rules import RULES, circle_rule, polar_rule
from sphpetsc.discretisation.kernels import (
    KERNELS,
    brookshaw_weight,
    kernel,
    kernel_coefficients,
    kernel_derivative,
    kernel_order,
    node_weights,
    radial_moment,
    radial_weight,
)

H_VALUES = (0.05, 0.3, 1.0, 2.5)


# ---------------------------------------------------------------------------- kernel


@pytest.mark.parametrize("h", H_VALUES)
def test_kernel_integrates_to_one_polar(h):
    # ∫_disk W dx = 2π ∫_0^h W(h, r) r dr
    val, _ = integrate.quad(lambda r: 2.0 * np.pi * r * kernel(h, r), 0.0, h,
                              epsabs=1e-14, epsrel=1e-13)
    assert abs(val - 1.0) < 1e-12


@pytest.mark.parametrize("h", (0.2, 1.7))
def test_kernel_integrates_to_one_cartesian(h):
    # a 2-D Gauss–Legendre product rule on [-h, h]² of W (smooth up to r = h; the kink
    # of the cut-off limits the accuracy, so a fine rule and a loose tolerance)
    xg, wg = np.polynomial.legendre.leggauss(800)
    x, y = np.meshgrid(h * xg, h * xg)
    w = np.outer(wg, wg) * h * h
    total = np.sum(w * kernel(h, np.hypot(x, y)))
    assert abs(total - 1.0) < 1e-5


def test_kernel_values_and_support():
    h = 0.7
    assert float(kernel(h, 0.0)) == pytest.approx(3.0 / (np.pi * h**2), rel=1e-14)
    r = np.array([h, 1.2 * h, 5.0 * h])
    assert np.all(kernel(h, r) == 0.0)
    assert np.all(kernel_derivative(h, r) == 0.0)
    assert np.all(brookshaw_weight(h, r) == 0.0)
    # positive and strictly decreasing inside the support
    rr = np.linspace(0.0, 0.999 * h, 50)
    vals = kernel(h, rr)
    assert np.all(vals > 0.0)
    assert np.all(np.diff(vals) < 0.0)


@pytest.mark.parametrize("h", H_VALUES)
def test_kernel_derivative_matches_finite_differences(h):
    r = np.linspace(0.02, 0.98, 37) * h
    eps = 1e-5 * h
    fd = (kernel(h, r + eps) - kernel(h, r - eps)) / (2.0 * eps)
    an = kernel_derivative(h, r)
    scale = np.max(np.abs(an))
    assert np.max(np.abs(fd - an)) < 1e-8 * scale
    assert np.all(an < 0.0)


@pytest.mark.parametrize("h", H_VALUES)
def test_brookshaw_weight_is_twice_derivative_over_r(h):
    r = np.linspace(0.01, 0.99, 41) * h
    expected = 2.0 * kernel_derivative(h, r) / r
    got = brookshaw_weight(h, r)
    assert np.allclose(got, expected, rtol=1e-13, atol=0.0)
    # and the closed form −24 (h² − r²)/(π h⁶), also at r = 0 where W'/r is a limit
    assert np.allclose(got, -24.0 * (h**2 - r**2) / (np.pi * h**6), rtol=1e-13, atol=0.0)
    assert float(brookshaw_weight(h, 0.0)) == pytest.approx(-24.0 / (np.pi * h**4), rel=1e-14)


@pytest.mark.parametrize("h", (0.4, 1.3))
def test_brookshaw_laplacian_of_quadratic_sign(h):
    # Brookshaw: Δu(x_i) ≈ 2 ∫ (u_i − u(x)) W'(r)/r dx. With u = x² + y² = r² around
    # x_i = 0: ∫ (u(x) − u_i) · brookshaw_weight dx = 2π ∫_0^h r² w(r) r dr = −4 = −Δu.
    # (The docstrings of kernel.py state Δu ≈ ∫ (u(x) − u_i) · brookshaw_weight dx, which
    # has the opposite sign; the stencil does not use brookshaw_weight and is right.)
    val, _ = integrate.quad(lambda r: 2 * np.pi * r**3 * brookshaw_weight(h, r), 0.0, h,
                            epsabs=1e-13, epsrel=1e-13)
    assert val == pytest.approx(-4.0, rel=1e-12)
    # the discrete weight of METHOD.md, 24/(π h⁶) (h² − r²) = −brookshaw_weight, gives +4
    val, _ = integrate.quad(lambda r: 2 * np.pi * r**3 * 24 * (h**2 - r**2) / (np.pi * h**6),
                            0.0, h, epsabs=1e-13, epsrel=1e-13)
    assert val == pytest.approx(4.0, rel=1e-12)


# ---------------------------------------------------------------------------- kernel family


def _moment_numeric(name, k):
    # a polynomial integrand: 20-point Gauss–Legendre on [0, 1] is exact (to degree 39)
    x, w = np.polynomial.legendre.leggauss(20)
    r = (x + 1.0) / 2.0
    return float(np.sum(w / 2.0 * r ** (k + 1) * radial_weight(name, r)))


@pytest.mark.parametrize("name", KERNELS)
def test_kernel_moment_conditions(name):
    # M₂ = 2: the row is exact for u = x² + y² (Δu = 4); M₄ … M_(order) vanish; the next
    # moment does not (else the order would be higher)
    order = kernel_order(name)
    assert radial_moment(name, 2) == 2
    assert _moment_numeric(name, 2) == pytest.approx(2.0, rel=1e-13)
    for k in range(4, order + 1, 2):
        assert radial_moment(name, k) == 0
        assert abs(_moment_numeric(name, k)) < 1e-13
    assert radial_moment(name, order + 2) != 0
    assert abs(_moment_numeric(name, order + 2)) > 1e-2


def test_kernel_coefficients_match_method():
    # METHOD.md: 24 (1 − ρ²); 240 (1 − ρ²)(3/5 − ρ²); 480 (1 − ρ²)(1 − 4ρ² + 7/2 ρ⁴)
    assert kernel_coefficients("brookshaw") == (24,)
    assert kernel_coefficients("corrected4") == (240 * Fraction(3, 5), -240)
    assert kernel_coefficients("corrected6") == (480, -4 * 480, Fraction(7, 2) * 480)
    rho = np.linspace(0.0, 1.0, 11)
    t = rho**2
    assert np.allclose(radial_weight("corrected4", rho), 240 * (1 - t) * (0.6 - t),
                       rtol=1e-14, atol=1e-12)
    assert np.allclose(radial_weight("corrected6", rho), 480 * (1 - t) * (1 - 4 * t + 3.5 * t**2),
                       rtol=1e-14, atol=1e-12)
    assert kernel_order("corrected6") == 6


@pytest.mark.parametrize("name,h", [("brookshaw", 1.0), ("corrected4", 0.3),
                                    ("corrected6", 0.05), ("corrected6", 0.7)])
@pytest.mark.parametrize("extra", [1, 2])
def test_kernel_row_on_polynomials(name, h, extra):
    # with a rule exact for the integrand, the row Σ_j B_j w_j/h² (u(x + hξ_j) − u(x)) is
    # the exact Laplacian of every polynomial of degree ≤ order + 1 (the Taylor terms beyond
    # are Δ^m u with m > order/2, zero); one degree more and it is not
    rule = circle_rule({"brookshaw": 21, "corrected4": 21, "corrected6": 43}[name])
    w = node_weights(name, rule.weights, rule.radii)
    x0 = np.array([0.3, -0.2])
    deg = kernel_order(name) + extra
    rng = np.random.default_rng(1)
    coef = rng.normal(size=(deg + 1, deg + 1))

    def u(p):
        x, y = p[..., 0], p[..., 1]
        return sum(coef[a, b] * x**a * y**b for a in range(deg + 1) for b in range(deg + 1 - a))

    def lap(p):
        x, y = p[..., 0], p[..., 1]
        out = 0.0
        for a in range(deg + 1):
            for b in range(deg + 1 - a):
                if a >= 2:
                    out += coef[a, b] * a * (a - 1) * x ** (a - 2) * y**b
                if b >= 2:
                    out += coef[a, b] * b * (b - 1) * x**a * y ** (b - 2)
        return out

    row = np.sum(w * (u(x0 + h * rule.points) - u(x0))) / h**2
    if extra == 1:
        assert row == pytest.approx(lap(x0), rel=1e-10, abs=1e-9)
    else:  # the first moment that does not vanish: an error of order h^order
        assert abs(row - lap(x0)) > 1e-3 * h ** kernel_order(name)


def test_kernel_rejects_unknown_name():
    with pytest.raises(ValueError, match=r"kernel must be one of \['brookshaw', 'corrected4'"):
        radial_weight("gauss", np.zeros(3))


# ---------------------------------------------------------------------------- quadrature


def disk_moment(a: int, b: int) -> float:
    """∫ x^a y^b over the unit disk."""
    if a % 2 or b % 2:
        return 0.0
    return 2.0 * gamma((a + 1) / 2) * gamma((b + 1) / 2) / ((a + b + 2) * gamma((a + b + 2) / 2))


def disk_moment_shifted(a: int, b: int, cx: float, cy: float, h: float) -> float:
    """∫ x^a y^b over the disk of radius h around (cx, cy), by the binomial expansion."""
    total = 0.0
    for i in range(a + 1):
        for j in range(b + 1):
            total += (comb(a, i) * comb(b, j) * cx ** (a - i) * cy ** (b - j)
                      * h ** (i + j + 2) * disk_moment(i, j))
    return total


def _numeric_moment(a, b):
    def inner(theta):
        c, s = np.cos(theta), np.sin(theta)
        # ∫_0^1 r^(a+b+1) dr = 1/(a+b+2)
        return c**a * s**b / (a + b + 2)

    val, _ = integrate.quad(inner, 0.0, 2 * np.pi, epsabs=1e-14, epsrel=1e-13, limit=200)
    return val


@pytest.mark.parametrize("a,b", [(0, 0), (2, 0), (0, 2), (2, 2), (4, 2), (6, 0), (1, 3),
                                 (3, 0), (4, 4), (8, 2), (5, 5)])
def test_disk_moment_formula_matches_numeric_integral(a, b):
    exact = disk_moment(a, b)
    num = _numeric_moment(a, b)
    assert abs(num - exact) < 1e-13
    # and a direct 2-D integral in polar coordinates for a few
    if a + b <= 4:
        val, _ = integrate.dblquad(lambda r, t: (r * np.cos(t)) ** a * (r * np.sin(t)) ** b * r,
                                   0.0, 2 * np.pi, 0.0, 1.0, epsabs=1e-13, epsrel=1e-13)
        assert abs(val - exact) < 1e-11


def test_disk_moment_known_values():
    assert disk_moment(0, 0) == pytest.approx(np.pi, rel=1e-15)
    assert disk_moment(2, 0) == pytest.approx(np.pi / 4, rel=1e-15)
    assert disk_moment(2, 2) == pytest.approx(np.pi / 24, rel=1e-15)


@pytest.mark.parametrize("n,degree", [(7, 5), (21, 9), (43, 13), (56, 13)])
def test_rule_exact_up_to_its_degree(n, degree):
    rule = circle_rule(n)
    assert rule.degree == degree
    assert rule.n == n
    for d in range(degree + 1):
        for a in range(d + 1):
            b = d - a
            got = rule.integrate(lambda x, y, a=a, b=b: x**a * y**b)
            assert abs(got - disk_moment(a, b)) < 1e-13, (n, a, b, got)


@pytest.mark.parametrize("n,degree", [(7, 5), (21, 9), (43, 13), (56, 13)])
def test_rule_not_exact_beyond_its_degree(n, degree):
    rule = circle_rule(n)
    d = degree + 1
    errs = [abs(rule.integrate(lambda x, y, a=a: x**a * y ** (d - a)) - disk_moment(a, d - a))
            for a in range(d + 1)]
    assert max(errs) > 1e-6
    # y^d in particular (measured: 4.9e-2 for the 7-point, 2.3e-3 for the 21-point rule)
    assert errs[0] > 1e-6


@pytest.mark.parametrize("n", RULES)
def test_rule_weights_and_nodes(n):
    rule = circle_rule(n)
    assert abs(np.sum(rule.weights) - 1.0) < 1e-15
    assert np.all(rule.weights > 0)
    assert np.all(rule.radii <= 1.0)
    centred = np.flatnonzero(rule.radii == 0.0)
    assert len(centred) == (0 if n == 56 else 1)
    if len(centred):
        assert centred[0] == 0  # centre first
    assert rule.rho_max == pytest.approx(float(np.max(np.hypot(*rule.points.T))), rel=0)


def test_rule_tables_match_method():
    r7 = circle_rule(7)
    assert r7.weights[0] == pytest.approx(0.25, rel=1e-15)
    assert np.allclose(r7.weights[1:], 1 / 8, rtol=1e-15)
    assert np.allclose(r7.radii[1:], np.sqrt(2 / 3), rtol=1e-14)
    r21 = circle_rule(21)
    s6 = np.sqrt(6)
    assert r21.weights[0] == pytest.approx(1 / 9, rel=1e-15)
    assert np.allclose(sorted(r21.radii[1:]),
                       [np.sqrt((6 - s6) / 10)] * 10 + [np.sqrt((6 + s6) / 10)] * 10, rtol=1e-14)
    assert r21.rho_max == pytest.approx(np.sqrt((6 + s6) / 10), rel=1e-14)


@pytest.mark.parametrize("n", RULES)
@pytest.mark.parametrize("center,h", [((0.3, -0.7), 0.25), ((2.0, 1.5), 1.7), ((-1.0, 0.4), 0.01)])
def test_rule_on_shifted_scaled_disk(n, center, h):
    rule = circle_rule(n)
    cx, cy = center
    for a, b in [(0, 0), (1, 0), (2, 1), (3, 2), (1, 4)]:
        if a + b > rule.degree:
            continue
        exact = disk_moment_shifted(a, b, cx, cy, h)
        got = rule.integrate(lambda x, y, a=a, b=b: x**a * y**b, center=center, h=h)
        scale = max(1.0, abs(exact), np.pi * h**2 * (abs(cx) + h) ** a * (abs(cy) + h) ** b)
        assert abs(got - exact) < 1e-13 * scale, (a, b, got, exact)
    # area
    assert rule.integrate(lambda x, y: np.ones_like(x), center=center, h=h) == pytest.approx(
        np.pi * h**2, rel=1e-14)


def test_shifted_formula_against_numeric():
    # the binomial helper itself, against a direct integral
    cx, cy, h = 0.3, -0.2, 0.7
    val, _ = integrate.dblquad(
        lambda r, t: (cx + r * np.cos(t)) ** 3 * (cy + r * np.sin(t)) ** 2 * r,
        0.0, 2 * np.pi, 0.0, h, epsabs=1e-14, epsrel=1e-13)
    assert abs(val - disk_moment_shifted(3, 2, cx, cy, h)) < 1e-12


@pytest.mark.parametrize("degree", range(1, 18))
@pytest.mark.parametrize("centre", [False, True])
def test_polar_rule_exact_to_its_degree_and_not_beyond(degree, centre):
    rule = polar_rule(degree, centre)
    assert rule.degree == degree
    assert abs(rule.weights.sum() - 1.0) < 1e-14 and np.all(rule.weights > 0)
    err = [abs(rule.integrate(lambda x, y, a=a, b=d - a: x**a * y**b) - disk_moment(a, d - a))
           for d in range(degree + 1) for a in range(d + 1)]
    assert max(err) < 1e-13
    d = degree + 1
    beyond = [abs(rule.integrate(lambda x, y, a=a: x**a * y ** (d - a)) - disk_moment(a, d - a))
              for a in range(d + 1)]
    assert max(beyond) > 1e-8


def test_polar_rule_sizes():
    # degree 13: 4 rings of 14 (Gauss–Legendre in ρ²) or centre + 3 rings of 14 (Radau),
    # against 8 × 14 = 112 for Gauss–Legendre in ρ
    assert polar_rule(13).n == 56
    assert polar_rule(13, centre=True).n == 43
    assert circle_rule(43) is polar_rule(13, centre=True)
    with pytest.raises(ValueError, match="degree must be an integer"):
        polar_rule(0)


@pytest.mark.parametrize("bad", [5, 0, 8, 20, -7, 112])
def test_circle_rule_rejects_other_sizes(bad):
    with pytest.raises(ValueError, match=r"quadrature must be one of .*7.*21"):
        circle_rule(bad)


def test_circle_rule_arrays_read_only():
    rule = circle_rule(7)
    with pytest.raises(ValueError):
        rule.weights[0] = 1.0
