"""The SPH kernel of METHOD.md (paper eq. 3), Brookshaw's Laplacian weight, and the family of
radial weights from which the stencil takes its quadrature-node weights.

    W(h, r) = 3 / (π h⁶) · (h² − r²)²   for r < h,   0 otherwise,

normalised so that ∫_{|x|<h} W dx = 1. Brookshaw's approximation
Δu(x_i) ≈ 2 ∫ (u_i − u(x)) W'(r)/r dx uses W'(r)/r = −12 (h² − r²) / (π h⁶) < 0, so
Δu(x_i) ≈ 24/(π h⁶) ∫ (u(x) − u_i)(h² − r²) dx.

Kernels of the stencil
----------------------
Every kernel of :data:`KERNELS` is a radial weight w(ρ) = (1 − ρ²) p(ρ²) on the unit disk
(ρ = r/h), p a polynomial; row i of the Laplacian is

    Δu(x_i) ≈ (1/h_i²) Σ_j B_j w(ρ_j) (u(x_i + h_i ξ_j) − u_i),

the quadrature (B_j, ξ_j) of the disk average (1/(π h²)) ∫ (u − u_i) w dA / h². By the
Taylor expansion of docs/method/kernels.md, that average is (Δu/2) M₂ + (Δ²u/32) h² M₄ + … with the
radial moments M_k = ∫₀¹ ρ^{k+1} w(ρ) dρ. So w must have M₂ = 2 (the row is exact for
u = x² + y², Δu = 4), and its truncation error is O(h^{2n}) if M₄ = … = M_{2n} = 0.

``brookshaw``
    p = 24: the paper's weight, 24 (1 − ρ²) = −π h⁴ · :func:`brookshaw_weight`. Order 2.
``corrected4``
    p of degree 1 with M₄ = 0: w = 240 (1 − ρ²)(3/5 − ρ²). Order 4 (needs a degree-5 fit and
    a rule of degree ≥ 9).
``corrected6``
    p of degree 2 with M₄ = M₆ = 0: w = 480 (1 − ρ²)(1 − 4ρ² + 7/2 ρ⁴). Order 6 (a degree-7
    fit, a rule of degree ≥ 13).

The coefficients of p are not typed in: :func:`kernel_coefficients` solves the moment
conditions exactly in rational arithmetic.
"""

from __future__ import annotations

from fractions import Fraction
from functools import cache

import numpy as np

__all__ = [
    "KERNELS",
    "brookshaw_weight",
    "kernel",
    "kernel_coefficients",
    "kernel_derivative",
    "kernel_order",
    "node_weights",
    "radial_moment",
    "radial_weight",
]

#: Kernels of the stencil, by name; ``brookshaw`` (the paper's) is the default.
KERNELS = ("brookshaw", "corrected4", "corrected6")

# kernel → the number of vanishing radial moments beyond M₂ (M₄, M₆, …)
_VANISHING = {"brookshaw": 0, "corrected4": 1, "corrected6": 2}
_BROOKSHAW = Fraction(24)  # Brookshaw's weight 24(1 − ρ²): the paper's, not a solved one


def _check(name: str) -> None:
    if name not in KERNELS:
        raise ValueError(f"kernel must be one of {list(KERNELS)}, got {name!r}")


def _moment_of_term(k: int, power: int) -> Fraction:
    """M_k of the term (1 − ρ²) ρ^(2·power): ∫₀¹ ρ^(k+1+2p) (1 − ρ²) dρ, exactly."""
    e = k + 2 + 2 * power
    return Fraction(1, e) - Fraction(1, e + 2)


def _solve_exact(a: list[list[Fraction]], b: list[Fraction]) -> list[Fraction]:
    """Gauss–Jordan elimination in rational arithmetic (a small, nonsingular system)."""
    n = len(b)
    m = [[*row, bi] for row, bi in zip(a, b)]
    for c in range(n):
        piv = next(r for r in range(c, n) if m[r][c] != 0)
        m[c], m[piv] = m[piv], m[c]
        m[c] = [v / m[c][c] for v in m[c]]
        for r in range(n):
            if r != c and m[r][c] != 0:
                f = m[r][c]
                m[r] = [vr - f * vc for vr, vc in zip(m[r], m[c])]
    return [m[r][n] for r in range(n)]


@cache
def kernel_coefficients(name: str = "brookshaw") -> tuple[Fraction, ...]:
    """Coefficients (c₀, c₁, …) of p in w(ρ) = (1 − ρ²) Σ_l c_l ρ^(2l), exact rationals.

    For the corrected kernels they solve the moment conditions M₂ = 2 (exact on x² + y²)
    and M₄ = … = M_{2n} = 0 (n − 1 of them, n = the number of coefficients).

    Examples
    --------
    >>> [str(c) for c in kernel_coefficients("corrected4")]
    ['144', '-240']
    >>> [str(c) for c in kernel_coefficients("corrected6")]
    ['480', '-1920', '1680']
    """
    _check(name)
    if name == "brookshaw":
        return (_BROOKSHAW,)
    n = _VANISHING[name] + 1
    ks = [2] + [4 + 2 * i for i in range(n - 1)]  # M₂, then the moments that vanish
    a = [[_moment_of_term(k, p) for p in range(n)] for k in ks]
    b = [Fraction(2)] + [Fraction(0)] * (n - 1)
    return tuple(_solve_exact(a, b))


def kernel_order(name: str = "brookshaw") -> int:
    """The order of the kernel's truncation error, O(h^order): 2, 4 or 6."""
    _check(name)
    return 2 * (_VANISHING[name] + 1)


def radial_moment(name: str, k: int) -> Fraction:
    """M_k = ∫₀¹ ρ^(k+1) w(ρ) dρ of kernel ``name``, exactly."""
    return sum((c * _moment_of_term(k, p) for p, c in enumerate(kernel_coefficients(name))),
               Fraction(0))


def radial_weight(name: str, rho: np.ndarray) -> np.ndarray:
    """w(ρ) = (1 − ρ²) p(ρ²) of kernel ``name`` (not cut off: callers use ρ ≤ 1)."""
    t = np.asarray(rho, dtype=float) ** 2
    coef = [float(c) for c in kernel_coefficients(name)]
    p = np.full_like(t, coef[-1])
    for c in coef[-2::-1]:  # Horner in t = ρ²
        p = p * t + c
    return (1.0 - t) * p


def node_weights(name: str, weights: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """The stencil's node weights B_j w(ρ_j) of a circle rule (weights B_j, radii ρ_j).

    Row i of the Laplacian is Σ_j node_weights_j / h_i² · (u(x_i + h_i ξ_j) − u_i).
    """
    return np.asarray(weights, dtype=float) * radial_weight(name, radii)


def kernel(h: float | np.ndarray, r: np.ndarray) -> np.ndarray:
    """Kernel W(h, r) of METHOD.md; zero outside the support r ≥ h.

    Parameters
    ----------
    h : float or ndarray
        Support radius (> 0).
    r : ndarray
        Distances from the kernel centre.

    Returns
    -------
    ndarray
        W(h, r), broadcast over ``h`` and ``r``.
    """
    h = np.asarray(h, dtype=float)
    r = np.asarray(r, dtype=float)
    w = 3.0 / (np.pi * h**6) * (h**2 - r**2) ** 2
    return np.where(r < h, w, 0.0)


def kernel_derivative(h: float | np.ndarray, r: np.ndarray) -> np.ndarray:
    """dW/dr = −12 r (h² − r²) / (π h⁶) inside the support, 0 outside."""
    h = np.asarray(h, dtype=float)
    r = np.asarray(r, dtype=float)
    dw = -12.0 * r * (h**2 - r**2) / (np.pi * h**6)
    return np.where(r < h, dw, 0.0)


def brookshaw_weight(h: float | np.ndarray, r: np.ndarray) -> np.ndarray:
    """The weight 2 W'(r)/r of Brookshaw's Laplacian, = −24 (h² − r²) / (π h⁶).

    Δu(x_i) ≈ ∫ (u_i − u(x)) · brookshaw_weight(h, |x − x_i|) dx: the weight is negative,
    which is why the discrete row carries +24 (1 − ρ²) (kernel ``brookshaw`` of
    :func:`radial_weight`, = −π h⁴ · brookshaw_weight).
    """
    h = np.asarray(h, dtype=float)
    r = np.asarray(r, dtype=float)
    return np.where(r < h, -24.0 * (h**2 - r**2) / (np.pi * h**6), 0.0)
