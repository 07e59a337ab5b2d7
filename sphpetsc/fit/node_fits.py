"""The per-node least-squares fits of the numpy path, vectorised over the queries.

For a query q with neighbours p_m, z_m = (p_m − q)/s (s = the distance of the k-th
neighbour) and the Vandermonde V_ma = z_m^a (k × nm, monomials x, y, x², xy, y², … by
degree, the constant *last*), the value at q is e_cᵀ (VᵀV)⁻¹ Vᵀ u (e_c picks the
constant), so the coefficients are c = V (VᵀV)⁻¹ e_c. Two recipes (:data:`FITS`):

``cholesky`` (the default below degree :data:`~sphpetsc.fit.constants.QR_FROM`)
    VᵀV from the moments Σ_m z_m^(a+b), its Cholesky factor L, then (VᵀV) y = e_c by two
    triangular solves (the first is one division: e_c is last) and c = V y.
``qr`` (the default from it)
    Householder QR of V (LAPACK geqrf; Q as its nm reflectors, R nm × nm); with V = QR,
    c = Q R⁻ᵀ e_c, and as e_c is the last unit vector, R⁻ᵀ e_c = e_c / R_cc, so
    c = Q e_c / R_cc. The error is O(κ(V) ε) instead of O(κ(V)² ε).

A fit with a non-finite coefficient, Σ|c| above :data:`~sphpetsc.fit.constants.LIMIT`,
or one that does not reproduce its monomials (:data:`~sphpetsc.fit.constants.EXACTNESS`)
is reported as not determined. The compiled path (:mod:`sphpetsc.fit.compiled_fits`) runs
the same recipes one query at a time.
"""

from __future__ import annotations

import numpy as np

from sphpetsc.fit import monomials
from sphpetsc.fit.constants import EXACTNESS, LIMIT, RANK
from sphpetsc.fit.monomials import n_monomials

__all__ = ["FITS", "NodeFits"]

#: How a least-squares fit is solved: normal equations by Cholesky, or Householder QR.
FITS = ("cholesky", "qr")


class NodeFits:
    """The fits of one degree by one recipe (module docstring), with their scratch space
    kept between batches (fresh memory costs page faults)."""

    def __init__(self, degree: int, fit: str):
        if fit not in FITS:
            raise ValueError(f"lsq fit must be one of {list(FITS)}, got {fit!r}")
        self.degree, self.fit = degree, fit
        nm = n_monomials(degree)
        # the Gram matrix in the basis order (x, y, x², …, 1): the constant last, so that
        # (VᵀV)⁻¹ e₀ is one back substitution after the Cholesky factorisation
        self._gidx = monomials.gram_index(degree)
        self._basis = np.r_[1:nm, 0]  # the Vandermonde's columns (QR): the constant last
        self._work = None

    def _workspace(self, nq: int, k: int):
        """Scratch arrays of the fit for nq queries (kept: no page faults per batch)."""
        n2, nm = n_monomials(2 * self.degree), n_monomials(self.degree)
        if self._work is None or self._work[0] < nq * k:
            self._work = (nq * k, np.empty(n2 * nq * k), np.empty(n2 * nq),
                          np.empty(nm * nm * nq))
        _, mon, mom, chol = self._work
        return (mon[: n2 * nq * k].reshape(n2, nq, k), mom[: n2 * nq].reshape(n2, nq),
                chol[: nm * nm * nq].reshape(nm, nm, nq))

    def __call__(self, zx: np.ndarray, zy: np.ndarray, out: np.ndarray) -> np.ndarray:
        """Coefficients (Q, k) of the fits with scaled offsets z = (p − q)/s (Q, k), into
        ``out``, by the recipe of :attr:`fit`. Returns a mask (Q,) of the fits that are not
        determined."""
        if self.fit == "qr":
            return self.qr(zx, zy, out)
        return self.cholesky(zx, zy, out)

    def qr(self, zx: np.ndarray, zy: np.ndarray, out: np.ndarray) -> np.ndarray:
        """The QR recipe (module docstring): c = Q e_c / R_cc of V = QR, V (Q, k, nm)."""
        nm = len(self._basis)
        vand = monomials.values(np.stack([zx, zy], axis=-1), self.degree)[..., self._basis]
        with np.errstate(invalid="ignore", divide="ignore"):
            # Householder QR (LAPACK geqrf, as "raw": the reflectors v_i, τ_i and R in h,
            # transposed); Q e_c = H_0 … H_(nm−1) e_c applied here, O(k) per reflector,
            # instead of forming Q (orgqr), which costs as much again as the factorisation
            h, tau = np.linalg.qr(vand, mode="raw")
            x = out
            x[:] = 0.0
            x[:, nm - 1] = 1.0
            for i in range(nm - 1, -1, -1):
                v = h[:, i, i:]  # v_i below the diagonal; its leading 1 is implicit
                xi = x[:, i:]
                s = (xi[:, 0] + np.einsum("qk,qk->q", v[:, 1:], xi[:, 1:])) * tau[:, i]
                xi[:, 0] -= s
                xi[:, 1:] -= s[:, None] * v[:, 1:]
            x /= h[:, nm - 1, nm - 1][:, None]  # R_cc
        # |Q| ≤ 1, so Σ_m |c_m| ≤ √k / |R_cc|: a tiny R_cc is a V without full rank
        bad = ~np.isfinite(out).all(axis=1) | (np.abs(out).sum(axis=1) > LIMIT)
        # ... but a rank-deficient V need not give a large Σ|c|: what fails then is
        # exactness, Vᵀc = e_c (sphpetsc.fit.constants.EXACTNESS)
        moments = np.einsum("qk,qka->qa", out, vand)
        moments[:, nm - 1] -= 1.0
        # and a rank-deficient V has no unique c (two correct solvers differ by O(1))
        with np.errstate(invalid="ignore", divide="ignore"):
            rank = (np.abs(np.diagonal(h, axis1=1, axis2=2))
                    / np.linalg.norm(vand, axis=1)).min(axis=1)
            return bad | ~(np.abs(moments).max(axis=1) <= EXACTNESS) | ~(rank > RANK)

    def cholesky(self, zx: np.ndarray, zy: np.ndarray, out: np.ndarray) -> np.ndarray:
        """The normal-equations recipe (module docstring), vectorised over the queries."""
        nq, k = zx.shape
        deg = self.degree
        nm = n_monomials(deg)
        mon, mom, chol = self._workspace(nq, k)
        # monomials of degree 1 … 2·degree of every neighbour (the recurrence of
        # sphpetsc.fit.monomials), and their sums, the moments Σ_m z_m^α (one
        # matrix-vector product)
        parent, var = monomials.recurrence(2 * deg, 2)
        zs = (zx, zy)
        mon[1] = zx
        mon[2] = zy
        for a in range(3, len(parent) + 1):
            np.multiply(mon[parent[a - 1]], zs[var[a - 1]], out=mon[a])
        mom[0] = k
        np.dot(mon[1:].reshape(-1, k), np.ones(k), out=mom[1:].reshape(-1))
        # Cholesky factor L (lower) of the Gram matrix G_ab = mom[gidx[a, b]] (constant
        # monomial last), vectorised over the queries; only the lower triangle is used
        gidx = self._gidx
        with np.errstate(invalid="ignore", divide="ignore"):
            for j in range(nm):
                lj = chol[j, :j]
                piv = chol[j, j]
                np.subtract(mom[gidx[j, j]], np.einsum("pq,pq->q", lj, lj), out=piv)
                np.sqrt(piv, out=piv)
                if j + 1 < nm:
                    below = chol[j + 1:, j]
                    np.take(mom, gidx[j + 1:, j], axis=0, out=below)
                    if j:
                        below -= np.einsum("ipq,pq->iq", chol[j + 1:, :j], lj)
                    below /= piv
            # (VᵀV) y = e_last: L w = e_last gives w = e_last / L_ll, then Lᵀ y = w
            y = np.empty((nm, nq))
            y[nm - 1] = 1.0 / chol[nm - 1, nm - 1] ** 2
            for i in range(nm - 2, -1, -1):
                y[i] = -np.einsum("pq,pq->q", chol[i + 1:, i], y[i + 1:]) / chol[i, i]
        c = np.einsum("aqk,aq->qk", mon[1:nm], y[: nm - 1], out=out)
        c += y[nm - 1][:, None]
        # c is finite where y is (|z| ≤ 1 bounds every monomial by 1, so Σ_m |c_m| ≤
        # k·Σ_a |y_a|): Σ_m |c_m| is summed only where that bound exceeds the limit
        bad = ~np.isfinite(y).all(axis=0)
        big = np.flatnonzero(k * np.abs(y).sum(axis=0) > LIMIT)
        if len(big):
            bad[big] |= np.abs(c[big]).sum(axis=1) > LIMIT
        # exactness Vᵀc = e_c (a rank-deficient V; see qr)
        err = np.abs(c.sum(axis=1) - 1.0)
        for a in range(1, nm):
            np.maximum(err, np.abs(np.einsum("qk,qk->q", c, mon[a])), out=err)
        with np.errstate(invalid="ignore"):
            return bad | ~(err <= EXACTNESS)

