"""Radial weights of the row from the moment conditions, in d = 2 or 3 dimensions.

Row i of the Laplacian is the rule's ball (disk) mean of a radial weight w(ρ), ρ = r/h:

    Δu(x_i) ≈ (1/h_i²) Σ_j B_j w(ρ_j) (u(x_i + h_i ξ_j) − u_i),   Σ_j B_j = 1.

For a smooth u the ball mean of (u(x_i + y) − u_i) w(|y|/h) is, by the Taylor series and
the isotropy of the ball (the sphere mean of (n·∇)^{2m} is c_m(d) (2m)! Δ^m, odd terms
vanish),

    (1/h²) mean(…) = d Σ_{m ≥ 1} c_m(d) h^{2m−2} M_{2m} Δ^m u,
    c_m(d) = Γ(d/2) Γ(m + 1/2) / (√π Γ(m + d/2) (2m)!),   M_k = ∫₀¹ ρ^{k+d−1} w(ρ) dρ.

c_1(d) = 1/(2d), so the first term is (M₂/2) Δu in every dimension: **M₂ = 2** normalises
the row (exact on u = |x|², Δu = 2d), and M₄ = … = M_{2n} = 0 makes the truncation error
O(h^{2n}). Every kernel is w(ρ) = (1 − ρ²) Σ_l c_l ρ^{2l} (zero on the rim, as Brookshaw's),
so the conditions are a linear system for the c_l, solved here in exact rationals with
sympy. ``dim=2`` reproduces :mod:`sphpetsc.discretisation.kernels` (24, 240 (1 − ρ²)(3/5 − ρ²), …);
in 3D:

==============  ==========================================  =====  ==========
kernel          w(ρ) in 3D                                   order  W = mean w
==============  ==========================================  =====  ==========
``brookshaw``   35 (1 − ρ²)                                  2      14
``corrected4``  (3465/8) (1 − ρ²)(7/11 − ρ²)                 4      36
``corrected6``  (3465/64) (1 − ρ²)(21 − 78 ρ² + 65 ρ⁴)          6      66
==============  ==========================================  =====  ==========

W = Σ_j B_j w_j = d M₀ (the rule integrates w exactly) is the weight sum of the
per-particle row Δp(x_i) + (W/h²)(p(x_i) − u_i) (docs/method/kernels3d.md). ``python -m
sphpetsc.discretisation.kernels3d docs/method/kernels3d.md`` writes the derivation page.
"""

from __future__ import annotations

import sys
from fractions import Fraction
from functools import cache
from pathlib import Path

import numpy as np
import sympy as sp

from sphpetsc.discretisation.kernels import KERNELS, kernel_order

__all__ = [
    "kernel_coefficients",
    "main",
    "node_weights",
    "radial_moment",
    "radial_weight",
    "taylor_factor",
    "weight_sum",
    "write_page",
]

_RHO = sp.Symbol("rho", positive=True)


def _check(name: str, dim: int) -> None:
    """``name`` one of :data:`~sphpetsc.discretisation.kernels.KERNELS` (the kernels and
    their orders are the 2D module's, one list for both dimensions), ``dim`` 2 or 3."""
    kernel_order(name)  # one line for an unknown kernel
    if dim not in (2, 3):
        raise ValueError(f"dim must be 2 or 3, got {dim!r}")


def _term_moment(k: int, power: int, dim: int) -> sp.Rational:
    """∫₀¹ ρ^(k+d−1) (1 − ρ²) ρ^(2·power) dρ, exactly."""
    e = k + dim + 2 * power
    return sp.Rational(1, e) - sp.Rational(1, e + 2)


@cache
def kernel_coefficients(name: str = "corrected4", dim: int = 3) -> tuple[Fraction, ...]:
    """(c₀, c₁, …) of w(ρ) = (1 − ρ²) Σ_l c_l ρ^(2l): M₂ = 2 and M₄ = … = 0, exactly.

    In 2D, Brookshaw's weight is the paper's 24 (1 − ρ²), which these conditions also give.

    Examples
    --------
    >>> [str(c) for c in kernel_coefficients("corrected4", 3)]
    ['2205/8', '-3465/8']
    >>> [str(c) for c in kernel_coefficients("corrected4", 2)]
    ['144', '-240']
    >>> [str(c) for c in kernel_coefficients("brookshaw", 3)]
    ['35']
    """
    _check(name, dim)
    n = kernel_order(name) // 2  # M₂ = 2 and the n − 1 moments after it vanish
    ks = [2] + [4 + 2 * i for i in range(n - 1)]
    a = sp.Matrix([[_term_moment(k, p, dim) for p in range(n)] for k in ks])
    b = sp.Matrix([2] + [0] * (n - 1))
    sol = a.LUsolve(b)
    return tuple(Fraction(int(sp.fraction(v)[0]), int(sp.fraction(v)[1])) for v in sol)


def _w_expr(name: str, dim: int) -> sp.Expr:
    coef = kernel_coefficients(name, dim)
    return (1 - _RHO**2) * sum(sp.Rational(c.numerator, c.denominator) * _RHO ** (2 * i)
                               for i, c in enumerate(coef))


def radial_moment(name: str, k: int, dim: int = 3) -> Fraction:
    """M_k = ∫₀¹ ρ^(k+d−1) w(ρ) dρ, exactly."""
    _check(name, dim)
    v = sp.integrate(_RHO ** (k + dim - 1) * _w_expr(name, dim), (_RHO, 0, 1))
    num, den = sp.fraction(sp.nsimplify(v))
    return Fraction(int(num), int(den))


def weight_sum(name: str, dim: int = 3) -> Fraction:
    """W = the ball (disk) mean of w = d · M₀: Σ_j B_j w(ρ_j) of any rule exact for w,
    the centre node included."""
    return dim * radial_moment(name, 0, dim)


def taylor_factor(m: int, dim: int = 3) -> sp.Rational:
    """c_m(d): the sphere mean of (n·∇)^{2m}/(2m)! is c_m(d) r^{2m} Δ^m (module doc)."""
    return sp.simplify(sp.gamma(sp.Rational(dim, 2)) * sp.gamma(m + sp.Rational(1, 2))
                       / (sp.sqrt(sp.pi) * sp.gamma(m + sp.Rational(dim, 2))
                          * sp.factorial(2 * m)))


def radial_weight(name: str, rho: np.ndarray, dim: int = 3) -> np.ndarray:
    """w(ρ) of kernel ``name`` in ``dim`` dimensions (callers use ρ ≤ 1)."""
    t = np.asarray(rho, dtype=float) ** 2
    coef = [float(c) for c in kernel_coefficients(name, dim)]
    p = np.full_like(t, coef[-1])
    for c in coef[-2::-1]:  # Horner in t = ρ²
        p = p * t + c
    return (1.0 - t) * p


def node_weights(name: str, weights: np.ndarray, radii: np.ndarray, dim: int = 3
                 ) -> np.ndarray:
    """The row's node weights B_j w(ρ_j) of a rule with weights B_j at radii ρ_j."""
    return np.asarray(weights, dtype=float) * radial_weight(name, radii, dim)


# ------------------------------------------------------------------------ the page


def _frac(v) -> str:
    v = sp.nsimplify(v)
    return str(v).replace("**", "^")


def page() -> str:
    """The derivation page docs/method/kernels3d.md, computed here (sympy, exact)."""
    from sphpetsc.discretisation.ball_rules import ball_rule

    lines = [
        "# Kernels in three dimensions",
        "",
        "Written by `python -m sphpetsc.discretisation.kernels3d docs/method/kernels3d.md` "
        "(sympy, exact rationals); the code is `sphpetsc/discretisation/kernels3d.py`, "
        "the rules `sphpetsc/discretisation/ball_rules.py`. The 2D derivation is "
        "[kernels.md](kernels.md); this page repeats it over the ball.",
        "",
        "## The row and its Taylor series",
        "",
        "Row i is the rule's ball mean of a radial weight w(ρ), ρ = r/h:",
        "",
        "    Δu(x_i) ≈ (1/h_i²) Σ_j B_j w(ρ_j) (u(x_i + h_i ξ_j) − u_i),   Σ_j B_j = 1.",
        "",
        "On a ball centred at x_i the odd Taylor terms vanish and the sphere mean of "
        "(n·∇)^{2m}/(2m)! is c_m(d) Δ^m, c_m(d) = Γ(d/2) Γ(m + 1/2) / (√π Γ(m + d/2) (2m)!), "
        "so with M_k = ∫₀¹ ρ^{k+d−1} w(ρ) dρ",
        "",
        "    (1/h²) mean((u − u_i) w) = d Σ_m c_m(d) h^{2m−2} M_{2m} Δ^m u.",
        "",
        "| m | c_m(2) | c_m(3) | d·c_m(d) in 3D |",
        "|---|---|---|---|",
    ]
    for m in (1, 2, 3):
        c2, c3 = taylor_factor(m, 2), taylor_factor(m, 3)
        lines.append(f"| {m} | {_frac(c2)} | {_frac(c3)} | {_frac(3 * c3)} |")
    lines += [
        "",
        "d·c₁(d) = 1/2 in both dimensions: M₂ = 2 normalises the row (exact on |x|², "
        "Δ = 2d), and M₄ = … = M_{2n} = 0 leaves an O(h^{2n}) truncation error. With "
        "w = (1 − ρ²) Σ_l c_l ρ^{2l} each moment is linear in the c_l:",
        "",
        "    ∫₀¹ ρ^{k+d−1} (1 − ρ²) ρ^{2l} dρ = 1/(k + d + 2l) − 1/(k + d + 2 + 2l).",
        "",
        "## The kernels",
        "",
        "| kernel | d | conditions | c_l | w(ρ) | M₂ | next moment | W = d·M₀ |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for dim in (2, 3):
        for name in KERNELS:
            n = kernel_order(name) // 2
            cond = "M₂ = 2" + "".join(f", M{_sub(4 + 2 * i)} = 0" for i in range(n - 1))
            coef = kernel_coefficients(name, dim)
            w = _w_text(coef)
            nxt = 2 * n + 2
            lines.append(
                f"| `{name}` | {dim} | {cond} | {', '.join(str(c) for c in coef)} | "
                f"{w} | {radial_moment(name, 2, dim)} | M{_sub(nxt)} = "
                f"{radial_moment(name, nxt, dim)} | {weight_sum(name, dim)} |")
    lines += [
        "",
        "The 2D rows repeat `sphpetsc.discretisation.kernels` (24, 144 − 240ρ², "
        "480 − 1920ρ² + 1680ρ⁴ "
        "times (1 − ρ²)), and the 3D ones give METHOD.md's table: Brookshaw 35 (1 − ρ²) "
        "with W = 14, and the order-4 kernel (3465/8)(1 − ρ²)(7/11 − ρ²) with **W = 36**, "
        "the value of issue 20. The next moment does not vanish, so each kernel is of the "
        "order claimed and no more.",
        "",
        "## The per-particle row and its weight sum",
        "",
        "With one fit p per particle, valued at every node, and a rule exact for w·p:",
        "",
        "    (1/h²) Σ_j B_j w_j (p(x_i + h ξ_j) − u_i) = Δp(x_i) + (W/h²)(p(x_i) − u_i),",
        "",
        "where W is the sum over the nodes that are valued by the fit. The ball rules have "
        "a centre node (Gauss–Radau in t = ρ²). Valued by the fit like the others, it "
        "adds B₀w(0)(p(x_i) − u_i) and W = d·M₀; skipped, as the 2D stencil skips it "
        "(u(x_i) − u_i = 0 for a per-node value), W is d·M₀ − B₀w(0):",
        "",
        "| kernel | rule (degree, nodes) | B₀ | B₀ w(0) | W with the centre | W without |",
        "|---|---|---|---|---|---|",
    ]
    for name, deg in (("brookshaw", 5), ("corrected4", 9), ("corrected6", 13)):
        rule = ball_rule(deg)
        b0 = Fraction(float(rule.weights[0])).limit_denominator(10**6)
        w0 = kernel_coefficients(name, 3)[0]
        wsum = weight_sum(name, 3)
        numeric = float(np.sum(node_weights(name, rule.weights, rule.radii)))
        assert abs(numeric - float(wsum)) < 1e-10 * float(wsum), (numeric, wsum)
        lines.append(f"| `{name}` | {deg}, {rule.n} | {b0} | {b0 * w0} | {wsum} "
                     f"(rule: {numeric:.12g}) | {wsum - b0 * w0} "
                     f"(= {float(wsum - b0 * w0):.6g}) |")
    lines += [
        "",
        "Both are consistent (the residual p(x_i) − u_i is O(dx^{p+1}) for a degree-p fit, "
        "divided by h²); they differ in stability. The 3D prototype of issue 20 used "
        "W = 36: the fit's Laplacian alone (W = 0) grew worse with N. "
        "[three_d_orders.md](../results/three_d/three_d_orders.md) quotes both choices as "
        "measured by the serial prototype (the product's rows skip the centre: W = 21.6).",
        "",
        "## Rules",
        "",
        "The integrand w·p has degree 2 + 3 = 5 (Brookshaw, cubic fit), 4 + 5 = 9 "
        "(corrected4, quintic) and 6 + 7 = 13 (corrected6, degree 7): ball rules of "
        "degrees 5, 9, 13 with 15, 77 and 235 nodes (the centre and 1, 2, 3 shells of "
        "14, 38, 78 sphere points). `tests/discretisation/test_ball_rules.py` checks every "
        "monomial up to "
        "the degree, and that the next degree fails.",
        "",
    ]
    return "\n".join(lines)


def _w_text(coef: tuple[Fraction, ...]) -> str:
    """w as c₀ (1 − ρ²)(1 + (c₁/c₀) ρ² + …), readable in a table."""
    terms = ["1"]
    for i, c in enumerate(coef[1:], start=1):
        r = c / coef[0]
        power = "ρ²" if i == 1 else f"ρ{_sup(2 * i)}"
        terms.append(f"{'−' if r < 0 else '+'} {abs(r)} {power}")
    inner = f" ({' '.join(terms)})" if len(coef) > 1 else ""
    return f"{coef[0]} (1 − ρ²){inner}"


def _sup(k: int) -> str:
    return str(k).translate(str.maketrans("0123456789", "⁰¹²³⁴⁵⁶⁷⁸⁹"))


def _sub(k: int) -> str:
    return str(k).translate(str.maketrans("0123456789", "₀₁₂₃₄₅₆₇₈₉"))


def write_page(path: str | Path) -> Path:
    """Write :func:`page` to ``path``."""
    path = Path(path)
    path.write_text(page(), encoding="utf-8")
    return path


def main(argv: list[str] | None = None) -> int:
    """``python -m sphpetsc.discretisation.kernels3d [PAGE]`` (default docs/method/kernels3d.md)."""
    args = sys.argv[1:] if argv is None else argv
    out = write_page(args[0] if args else "docs/method/kernels3d.md")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
