"""The SPH kernel of METHOD.md (paper eq. 3) and Brookshaw's Laplacian weight.

    W(h, r) = 3 / (π h⁶) · (h² − r²)²   for r < h,   0 otherwise,

normalised so that ∫_{|x|<h} W dx = 1. Brookshaw's approximation
Δu(x_i) ≈ 2 ∫ (u_i − u(x)) W'(r)/r dx uses W'(r)/r = −12 (h² − r²) / (π h⁶) < 0, so
Δu(x_i) ≈ 24/(π h⁶) ∫ (u(x) − u_i)(h² − r²) dx. (METHOD.md's first line writes
(u(x) − u_i), a sign slip; its 24/(π h⁶) form, which the stencil uses, is right.)
"""

from __future__ import annotations

import numpy as np

__all__ = ["brookshaw_weight", "kernel", "kernel_derivative"]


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
    which is why the discrete equation of METHOD.md carries a plus in front of 24/h².
    """
    h = np.asarray(h, dtype=float)
    r = np.asarray(r, dtype=float)
    return np.where(r < h, -24.0 * (h**2 - r**2) / (np.pi * h**6), 0.0)
