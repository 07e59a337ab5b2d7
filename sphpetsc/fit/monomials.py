"""Monomials in d variables (d = 2 or 3): exponents, values and derivatives.

Order: by total degree, then by descending exponent of the first variable, then of the
second, … In 2D that is 1, x, y, x², xy, y², …; in 3D 1, x, y, z, x², xy, xz, y², yz, z², …

All values come from one recurrence (:func:`recurrence`): every monomial of degree n ≥ 1
is a monomial of degree n − 1 (its *parent*) times one variable (the first whose exponent
is positive), so the values cost one multiplication each and no power is ever formed; the
compiled fits (:mod:`sphpetsc.fit.compiled_fits`) run the same table. Derivatives use
∂_k z^α = α_k z^{α − e_k}, a scaled value of another monomial of the same table.
"""

from __future__ import annotations

from functools import cache
from math import comb

import numpy as np

__all__ = [
    "exponents",
    "gradients",
    "gram_index",
    "index_of",
    "laplacians",
    "n_monomials",
    "recurrence",
    "values",
]


def n_monomials(degree: int, dim: int = 2) -> int:
    """The number of monomials of total degree ≤ ``degree`` in ``dim`` variables,
    C(degree + dim, dim): 6, 10, 21, 36 for degrees 2, 3, 5, 7 in 2D; 10, 20, 56, 120 in 3D."""
    return comb(degree + dim, dim)


def _check(degree: int, dim: int) -> None:
    if isinstance(degree, bool) or not isinstance(degree, (int, np.integer)) or degree < 0:
        raise ValueError(f"degree must be an integer ≥ 0, got {degree!r}")
    if dim not in (1, 2, 3):
        raise ValueError(f"dim must be 1, 2 or 3, got {dim!r}")


def _by_degree(n: int, dim: int) -> list[tuple[int, ...]]:
    if dim == 1:
        return [(n,)]
    return [(a, *rest) for a in range(n, -1, -1) for rest in _by_degree(n - a, dim - 1)]


@cache
def exponents(degree: int, dim: int) -> np.ndarray:
    """Exponents (M, dim) of the monomials of total degree ≤ ``degree`` (module order).

    Examples
    --------
    >>> exponents(1, 3).tolist()
    [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]]
    >>> exponents(2, 2)[3:].tolist()
    [[2, 0], [1, 1], [0, 2]]
    """
    _check(degree, dim)
    e = np.array([m for n in range(degree + 1) for m in _by_degree(n, dim)], dtype=np.int64)
    e.setflags(write=False)
    return e


@cache
def _lookup(degree: int, dim: int) -> dict[tuple[int, ...], int]:
    return {tuple(int(v) for v in row): i for i, row in enumerate(exponents(degree, dim))}


def index_of(alpha, degree: int) -> int:
    """The position of exponent ``alpha`` in :func:`exponents` (degree ≥ |alpha|)."""
    return _lookup(degree, len(alpha))[tuple(int(v) for v in alpha)]


@cache
def recurrence(degree: int, dim: int) -> tuple[np.ndarray, np.ndarray]:
    """(parent, variable) of every monomial after the constant: z^α = z^parent · z_var.

    Examples
    --------
    >>> [a.tolist() for a in recurrence(2, 2)]  # x, y, x², xy, y²
    [[0, 0, 1, 2, 2], [0, 1, 0, 0, 1]]
    """
    e = exponents(degree, dim)
    look = _lookup(degree, dim)
    parent = np.empty(len(e) - 1, dtype=np.int64)
    var = np.empty(len(e) - 1, dtype=np.int64)
    for i, row in enumerate(e[1:]):
        k = int(np.flatnonzero(row)[0])
        p = row.copy()
        p[k] -= 1
        parent[i], var[i] = look[tuple(int(v) for v in p)], k
    return parent, var


def values(z: np.ndarray, degree: int) -> np.ndarray:
    """z^α for every monomial: z (..., d) → (..., M), by the recurrence.

    Examples
    --------
    >>> values(np.array([2.0, 3.0, 5.0]), 2).tolist()
    [1.0, 2.0, 3.0, 5.0, 4.0, 6.0, 10.0, 9.0, 15.0, 25.0]
    """
    z = np.asarray(z, dtype=float)
    dim = z.shape[-1]
    _check(degree, dim)
    parent, var = recurrence(degree, dim)
    out = np.empty((*z.shape[:-1], len(parent) + 1))
    out[..., 0] = 1.0
    # parents always come before their children (lower degree), so one forward sweep
    for i, (p, k) in enumerate(zip(parent, var), start=1):
        np.multiply(out[..., p], z[..., k], out=out[..., i])
    return out


@cache
def gram_index(degree: int, dim: int = 2) -> np.ndarray:
    """G[a, b]: the position, among the monomials of degree ≤ 2·degree, of the product of
    monomials a and b of the basis (z_1, …, z_d, …, 1) (the constant *last*), so that the
    Gram matrix VᵀV of that basis is the moments Σ_m z_m^γ at G.

    Examples
    --------
    >>> gram_index(1).tolist()  # basis x, y, 1
    [[3, 4, 1], [4, 5, 2], [1, 2, 0]]
    """
    e = exponents(degree, dim)
    basis = np.r_[1:len(e), 0]
    sums = e[basis][:, None, :] + e[basis][None, :, :]
    out = np.array([[index_of(alpha, 2 * degree) for alpha in row] for row in sums],
                   dtype=np.int64)
    out.setflags(write=False)
    return out


@cache
def _derivative_maps(degree: int, dim: int):
    """For each variable k: (source index, factor α_k) of ∂_k z^α = α_k z^{α−e_k}
    (source 0 with factor 0 where α_k = 0)."""
    e = exponents(degree, dim)
    look = _lookup(degree, dim)
    src = np.zeros((dim, len(e)), dtype=np.int64)
    fac = np.zeros((dim, len(e)))
    for i, row in enumerate(e):
        for k in range(dim):
            if row[k] > 0:
                r = row.copy()
                r[k] -= 1
                src[k, i] = look[tuple(int(v) for v in r)]
                fac[k, i] = row[k]
    return src, fac


def gradients(z: np.ndarray, degree: int) -> np.ndarray:
    """∂_k z^α: z (..., d) → (..., d, M)."""
    v = values(z, degree)
    dim = np.asarray(z).shape[-1]
    src, fac = _derivative_maps(degree, dim)
    return np.stack([v[..., src[k]] * fac[k] for k in range(dim)], axis=-2)


def laplacians(z: np.ndarray, degree: int) -> np.ndarray:
    """Δ z^α = Σ_k α_k (α_k − 1) z^{α − 2e_k}: z (..., d) → (..., M)."""
    v = values(z, degree)
    dim = np.asarray(z).shape[-1]
    src, fac = _derivative_maps(degree, dim)
    out = np.zeros_like(v)
    for k in range(dim):
        # second derivative: apply the first-derivative map twice
        s2 = src[k][src[k]]
        f2 = fac[k] * fac[k][src[k]]
        out += v[..., s2] * f2
    return out
