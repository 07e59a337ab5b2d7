"""Least-squares fits that take a boundary condition as data (Hermite, as GMLS does).

A fit around a centre c to neighbours x_m (:func:`sphpetsc.fit.least_squares.fit`) uses
one datum per neighbour, its value u_m. Near a Neumann or Robin part of ∂D some of those
neighbours are *flux* particles b, whose value is not wanted in the fit: their condition

    k_b n_b·∇P(x_b) + α_b P(x_b) = g_b

is the datum instead (g_N for Neumann, α = 0; g_R for Robin). In the scaled offsets
z = (x − c)/s the condition's row of the design matrix is

    n_b·∇_z z^α (z_b) + (s α_b / k_b) z_b^α,    datum s g_b / k_b,

of the same size as a value row z_b^α (|z| ≤ 1). The fit is still exact for polynomials of
its degree whose data are exact (a polynomial satisfies its own condition), so every target
keeps its order; the coefficient of a flux row multiplies g_b (known: the right-hand side),
not u_b. docs/results/boundary_conditions/boundary_conditions.md measures why this, and not
the value of u_b, is what the rows near a flux part should use: the flux values then leave
the matrix of the interior rows, which keeps its Dirichlet-like spectrum.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sphpetsc.fit import monomials
from sphpetsc.fit.least_squares import LocalFits, qr_with_rank

__all__ = ["ConditionedFits", "conditioned_fit"]

_CHUNK = 4096  # centres per batch of the QR


@dataclass
class ConditionedFits:
    """QR fits whose flux neighbours carry their condition (module docstring).

    Attributes
    ----------
    fits : LocalFits
        The fits; their targets give one coefficient per datum (Q, ..., K).
    flux : ndarray of bool (Q, K)
        True where neighbour m of centre q is a flux datum (its g), not a value.
    data_scale : ndarray (Q, K)
        The factor from a datum's coefficient to g's: s/k_m at flux data, 0 at values.
    """

    fits: LocalFits
    flux: np.ndarray
    data_scale: np.ndarray

    @property
    def indices(self) -> np.ndarray:
        return self.fits.indices

    def split(self, coefficients: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(on values, on g) of target ``coefficients`` (Q, [P,] K): the first multiplies
        u_m (zero at flux data), the second g_m (zero at values)."""
        c = np.asarray(coefficients)
        if c.ndim == 2:
            return np.where(self.flux, 0.0, c), c * self.data_scale
        flux = self.flux[:, None, :]
        return np.where(flux, 0.0, c), c * self.data_scale[:, None, :]


def conditioned_fit(points: np.ndarray, centres: np.ndarray, indices: np.ndarray,
                    degree: int, flux: np.ndarray, normals: np.ndarray,
                    alpha: np.ndarray | None = None, k: np.ndarray | None = None
                    ) -> ConditionedFits:
    """Fits of total degree ``degree`` around ``centres`` to the neighbours ``indices``, the
    flux neighbours entering through their condition (module docstring).

    Parameters
    ----------
    points : ndarray (n, d)
    centres : ndarray (Q, d)
    indices : ndarray (Q, K)
        K ≥ the number of monomials; at least one neighbour per centre must be a value
        (a flux datum does not see constants).
    degree : int
    flux : ndarray of bool (Q, K) or (n,)
        Flux data, per neighbour or per particle.
    normals : ndarray (n, d)
        Outward unit normals (read at flux particles only).
    alpha, k : ndarray (n,), optional
        Robin α (default 0: Neumann) and the coefficient k (default 1) at the particles.

    Returns
    -------
    ConditionedFits

    Examples
    --------
    >>> rng = np.random.default_rng(1)
    >>> pts = np.vstack([rng.random((60, 2)), np.c_[np.zeros(8), np.linspace(0, 1, 8)]])
    >>> nrm = np.zeros_like(pts); nrm[60:, 0] = -1.0  # the side x = 0
    >>> flux = np.zeros(68, dtype=bool); flux[60:] = True
    >>> idx = np.argsort(((pts[:, None] - pts[None, :5]) ** 2).sum(2), axis=0)[:25].T
    >>> cf = conditioned_fit(pts, pts[:5], idx, 3, flux, nrm)
    >>> u = pts[:, 0] ** 3 + pts[:, 0] * pts[:, 1]
    >>> g = -(3 * pts[:, 0] ** 2 + pts[:, 1])  # ∂u/∂n on x = 0, n = (−1, 0)
    >>> cu, cg = cf.split(cf.fits.laplacian()[1])
    >>> bool(np.allclose((cu * u[idx] + cg * g[idx]).sum(1), 6 * pts[:5, 0]))
    True
    """
    points = np.asarray(points, dtype=float)
    dim = points.shape[1]
    centres = np.asarray(centres, dtype=float).reshape(-1, dim)
    indices = np.asarray(indices, dtype=np.int64)
    nq, kk = indices.shape
    flux = np.asarray(flux, dtype=bool)
    fl = flux[indices] if flux.shape != indices.shape else flux
    alpha = np.zeros(len(points)) if alpha is None else np.asarray(alpha, dtype=float)
    kv = np.ones(len(points)) if k is None else np.asarray(k, dtype=float)
    normals = np.asarray(normals, dtype=float)
    nm = monomials.n_monomials(degree, dim)
    if kk < nm:
        raise ValueError(f"a degree-{degree} fit in {dim}D needs at least {nm} neighbours "
                         f"(monomials), got {kk}")
    qs = np.empty((nq, kk, nm))
    rs = np.empty((nq, nm, nm))
    rank = np.empty(nq)
    scale = np.empty(nq)
    data_scale = np.zeros((nq, kk))
    for lo in range(0, nq, _CHUNK):
        hi = min(nq, lo + _CHUNK)
        idx = indices[lo:hi]
        off = points[idx] - centres[lo:hi, None, :]
        s = np.sqrt((off**2).sum(axis=2)).max(axis=1)
        s = np.where(s > 0, s, 1.0)
        scale[lo:hi] = s
        z = off / s[:, None, None]
        vand = monomials.values(z, degree)  # (q, K, M)
        f = fl[lo:hi]
        if f.any():
            qi, mi = np.nonzero(f)
            b = idx[qi, mi]
            grad = monomials.gradients(z[qi, mi][:, None, :], degree)[:, 0]  # (F, d, M)
            dn = np.einsum("fd,fdm->fm", normals[b], grad)
            vand[qi, mi] = dn + (s[qi] * alpha[b] / kv[b])[:, None] * vand[qi, mi]
            data_scale[lo + qi, mi] = s[qi] / kv[b]
        qs[lo:hi], rs[lo:hi], rank[lo:hi] = qr_with_rank(vand)
    fits = LocalFits(indices, centres, scale, qs, rs, rank, int(degree))
    return ConditionedFits(fits, fl, data_scale)

