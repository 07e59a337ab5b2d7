"""Ball and sphere rules (exactness on every monomial up to the degree, failure just
above) and the 3D kernels' moment conditions (sphpetsc.discretisation)."""

from fractions import Fraction

import numpy as np
import pytest

from sphpetsc.discretisation import kernels as kernel2d
from sphpetsc.discretisation import kernels3d
from sphpetsc.discretisation.ball_rules import (
    ball_rule,
    derive_octahedral_rule,
    monomial_ball_mean,
    monomial_sphere_mean,
    product_sphere_rule,
    sphere_rule,
)


def _monomials(n):
    return [(a, b, n - a - b) for a in range(n + 1) for b in range(n - a + 1)]


def _errors(points, weights, mean, degree):
    """Largest error over the monomials of degree ≤ degree, and over degree + 1 … + 2."""
    err = [0.0, 0.0]
    for n in range(degree + 3):
        for a, b, c in _monomials(n):
            v = weights @ (points[:, 0] ** a * points[:, 1] ** b * points[:, 2] ** c)
            k = 0 if n <= degree else 1
            err[k] = max(err[k], abs(v - mean(a, b, c)))
    return err


@pytest.mark.parametrize("degree, count", [(5, 14), (9, 38), (13, 78)])
def test_sphere_rules_exact_to_their_degree(degree, count):
    r = sphere_rule(degree)
    assert r.n == count
    assert np.allclose(np.linalg.norm(r.points, axis=1), 1.0, atol=1e-15)
    assert r.weights.min() > 0 and abs(r.weights.sum() - 1.0) < 1e-15
    ok, above = _errors(r.points, r.weights, monomial_sphere_mean, degree)
    assert ok < 1e-14
    assert above > 1e-6  # and no more: the next even degree fails


@pytest.mark.parametrize("degree, count, rho_max", [(5, 15, 0.8452), (9, 77, 0.9290),
                                                    (13, 235, 0.9591)])
def test_ball_rules_exact_to_their_degree(degree, count, rho_max):
    r = ball_rule(degree)
    assert r.n == count
    assert np.all(r.points[0] == 0.0)  # the centre first
    assert r.weights.min() > 0 and abs(r.weights.sum() - 1.0) < 1e-14
    assert r.rho_max < 1 and abs(r.rho_max - rho_max) < 1e-4
    ok, above = _errors(r.points, r.weights, monomial_ball_mean, degree)
    assert ok < 1e-14
    assert above > 1e-7


@pytest.mark.parametrize("degree", [1, 2, 3, 4, 7, 8, 11])
def test_product_rules_any_degree(degree):
    s = product_sphere_rule(degree)
    assert _errors(s.points, s.weights, monomial_sphere_mean, degree)[0] < 1e-14
    b = ball_rule(degree, sphere="product")
    assert _errors(b.points, b.weights, monomial_ball_mean, degree)[0] < 1e-14


def test_integrate_volume_and_second_moment():
    r = ball_rule(9)
    assert abs(r.integrate(lambda x, y, z: np.ones_like(x), (1, 2, 3), 2.0)
               - 4 / 3 * np.pi * 8) < 1e-12
    # ∫ |x − c|² over the ball of radius h: 4π h⁵/5
    v = r.integrate(lambda x, y, z: (x - 1) ** 2 + (y - 2) ** 2 + (z - 3) ** 2, (1, 2, 3), 0.5)
    assert abs(v - 4 * np.pi * 0.5**5 / 5) < 1e-14


def test_derivation_reproduces_the_degree9_table():
    rule, _ = derive_octahedral_rule(9, ("a1", "a3", "c"), tries=50)
    tab = sphere_rule(9)
    assert rule.n == 38
    assert np.allclose(np.sort(rule.weights), np.sort(tab.weights), atol=1e-13)


def test_bad_arguments():
    with pytest.raises(ValueError, match="degree must be one of"):
        ball_rule(7)
    with pytest.raises(ValueError, match="sphere must be"):
        ball_rule(5, sphere="lebedev")
    with pytest.raises(ValueError, match="degree must be"):
        sphere_rule(11)


# ---------------------------------------------------------------------------- kernels


@pytest.mark.parametrize("name", kernel2d.KERNELS)
def test_2d_coefficients_match_sphpetsc_kernel(name):
    assert kernels3d.kernel_coefficients(name, 2) == kernel2d.kernel_coefficients(name)


def test_3d_coefficients_and_weight_sums():
    assert kernels3d.kernel_coefficients("brookshaw") == (Fraction(35),)
    c0, c1 = kernels3d.kernel_coefficients("corrected4")
    assert c0 / -c1 == Fraction(7, 11) and -c1 == Fraction(3465, 8)
    assert kernels3d.weight_sum("brookshaw") == 14
    assert kernels3d.weight_sum("corrected4") == 36  # issue 20's W
    assert kernels3d.weight_sum("corrected6") == 66
    assert kernels3d.weight_sum("corrected4", 2) == 32  # docs/method/kernels.md


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("name", kernel2d.KERNELS)
def test_moments_vanish_and_next_does_not(dim, name):
    order = kernel2d.kernel_order(name)
    assert kernels3d.radial_moment(name, 2, dim) == 2
    for k in range(4, order + 1, 2):
        assert kernels3d.radial_moment(name, k, dim) == 0
    assert kernels3d.radial_moment(name, order + 2, dim) != 0
    # independently: a Gauss–Legendre integral of the float weight
    x, w = np.polynomial.legendre.leggauss(20)
    rho = (x + 1) / 2
    m2 = 0.5 * w @ (rho ** (2 + dim - 1) * kernels3d.radial_weight(name, rho, dim))
    assert abs(m2 - 2.0) < 1e-12


@pytest.mark.parametrize("name, degree", [("brookshaw", 5), ("corrected4", 9),
                                          ("corrected6", 13)])
def test_row_is_exact_on_polynomials_of_the_kernel_order(name, degree):
    """The rule's row (1/h²) Σ_j B_j w_j (P(x + h ξ_j) − P(x)) equals ΔP(x) for every
    polynomial of degree ≤ order + 1 (the kernel's vanishing moments)."""
    rule = ball_rule(degree)
    wj = kernels3d.node_weights(name, rule.weights, rule.radii)
    order = kernel2d.kernel_order(name)
    h, x = 0.3, np.array([0.2, -0.1, 0.4])
    for n in range(order + 2):
        for a, b, c in _monomials(n):
            q = x + h * rule.points
            p = q[:, 0] ** a * q[:, 1] ** b * q[:, 2] ** c
            p0 = x[0] ** a * x[1] ** b * x[2] ** c
            row = wj @ (p - p0) / h**2
            lap = sum(e * (e - 1) * np.prod(x ** (np.array([a, b, c]) - 2 * np.eye(3)[k]))
                      for k, e in enumerate((a, b, c)) if e >= 2)
            assert abs(row - lap) < 1e-10 * (1 + abs(lap)), (a, b, c)


def test_page_writes(tmp_path):
    out = kernels3d.write_page(tmp_path / "k.md")
    text = out.read_text()
    assert "W = 36" in text and "3465/8" in text
