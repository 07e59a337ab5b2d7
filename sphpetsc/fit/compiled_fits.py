"""The compiled (numba) least-squares fits of one query: the pieces the kernels call.

Every fit works on the scaled offsets z = (p − c)/s of its k neighbours (z (d, k), one
contiguous row per variable) and on one table of the monomials (:class:`FitTables`, from
:mod:`sphpetsc.fit.monomials`): the values come from its recurrence
(:func:`monomials_into`), the Gram matrix from its moment index. Two recipes, as on the
numpy path (:mod:`sphpetsc.fit.node_fits`):

- :func:`fit_normal`: the normal equations, moments Σ z^α, the Gram matrix with the
  constant monomial last, Cholesky, c = V (VᵀV)⁻¹ e_const;
- Householder QR (:func:`householder`, one for both uses): with the constant column last
  (:func:`fit_qr`), c = Q R⁻ᵀ e_const = q_last / r_last,last, the residual r of fitting
  the constant by the other monomials, c = r / (r·r); with the constant first
  (:func:`qr_factor`), the factors kept to evaluate the fit at many points
  (:func:`qr_evaluate`, one fit per particle).

:func:`exactness_error` measures how well a fit reproduces its monomials (a rank-deficient
V does not: :data:`~sphpetsc.fit.constants.EXACTNESS`). The fits may reassociate and fuse
(vectorised sums); none assumes finite values (the non-finite check must see NaN and inf).
Dimension-free: d, the monomial counts and the recurrence come from the arrays.
"""

from __future__ import annotations

from functools import cache
from typing import NamedTuple

import numba
import numpy as np

from sphpetsc.fit import monomials
from sphpetsc.neighbours.jit import kernel

__all__ = ["FIT_MATH", "FitTables", "Scratch", "apply_q", "exactness_error", "fit_normal",
           "fit_qr", "fit_tables", "householder", "moment_cholesky", "monomials_into",
           "qr_evaluate",
           "qr_factor", "r_transposed_solve", "r_transposed_solve_many", "scratch"]

#: numba's fastmath flags of the fits: reassociate and fuse, never assume finite values.
FIT_MATH = {"reassoc", "contract", "arcp"}


class FitTables(NamedTuple):
    """The monomials of degree ≤ 2·degree (the normal equations' moments need them)."""

    parent: np.ndarray  #: (n2,) z^α_a = z^α_parent[a] · z_var[a] (entry 0, the constant, unused)
    var: np.ndarray  #: (n2,) the variable of that product
    gidx: np.ndarray  #: (nm, nm) the Gram matrix's moments (:func:`monomials.gram_index`)


@cache
def fit_tables(degree: int, dim: int = 2) -> FitTables:
    """The :class:`FitTables` of a degree, in the numpy path's monomial order."""
    parent, var = monomials.recurrence(2 * degree, dim)
    return FitTables(np.r_[0, parent].astype(np.int64), np.r_[0, var].astype(np.int64),
                     np.ascontiguousarray(monomials.gram_index(degree, dim)))


class Scratch(NamedTuple):
    """The work arrays of one query's search and fit (k neighbours, nm monomials)."""

    bd2: np.ndarray  #: (k,) squared distances of the k nearest
    slots: np.ndarray  #: (k,) their slots in the cell index's order
    idx: np.ndarray  #: (k,) their indices (the particles' original order)
    z: np.ndarray  #: (d, k) scaled offsets, one row per variable
    c: np.ndarray  #: (k,) coefficients
    mon: np.ndarray  #: (n2, k) monomials of the normal equations
    mom: np.ndarray  #: (n2,) moments
    chol: np.ndarray  #: (nm, nm) Cholesky factor
    y: np.ndarray  #: (nm,) the Gram system's solution
    vt: np.ndarray  #: (nm, k) Vᵀ, then its Householder factors
    tau: np.ndarray  #: (nm,) reflector factors
    cnorm: np.ndarray  #: (nm,) column norms of V
    rdiag: np.ndarray  #: (nm,) diagonal of R
    phi: np.ndarray  #: (nm, 1) monomials at an evaluation point
    e: np.ndarray  #: (d, 1) an evaluation point, scaled
    w: np.ndarray  #: (nm,) R⁻ᵀ φ


@kernel()
def scratch(nm, n2, k, d):
    """A :class:`Scratch` for k neighbours in d variables, nm monomials (n2 of twice the
    degree)."""
    return Scratch(np.empty(k), np.empty(k, dtype=np.int64), np.empty(k, dtype=np.int64),
                   np.empty((d, k)),
                   np.empty(k), np.empty((n2, k)), np.empty(n2), np.empty((nm, nm)),
                   np.empty(nm), np.empty((nm, k)), np.empty(nm), np.empty(nm), np.empty(nm),
                   np.empty((nm, 1)), np.empty((d, 1)), np.empty(nm))


@numba.njit(inline="always")
def monomials_into(out, z, k, count, parent, var, shift):
    """Rows a − shift of ``out`` (1 ≤ a < count) ← the monomials a of z (d, k), by the
    recurrence (one product each; the d of degree 1 copied); the constant's row is the
    caller's."""
    d = z.shape[0]
    for a in range(1, d + 1):  # x, y (, z): the monomials of degree 1 come first
        oa, za = out[a - shift], z[a - 1]
        for m in range(k):
            oa[m] = za[m]
    for a in range(d + 1, count):  # 1-d row slices: unit-stride loops LLVM vectorises
        oa, op, za = out[a - shift], out[parent[a] - shift], z[var[a]]
        for m in range(k):
            oa[m] = op[m] * za[m]


@numba.njit(inline="always")
def moment_cholesky(mom, gidx, nm, chol):
    """The lower Cholesky factor of the Gram matrix G_ab = mom[gidx[a, b]] into ``chol``;
    False if a pivot was not positive (the factor then holds NaN: not a fit)."""
    ok = True
    for j in range(nm):
        t = mom[gidx[j, j]]
        for p in range(j):
            t -= chol[j, p] * chol[j, p]
        ok = ok and t > 0.0
        piv = np.sqrt(t)
        chol[j, j] = piv
        for i in range(j + 1, nm):
            t = mom[gidx[i, j]]
            for p in range(j):
                t -= chol[i, p] * chol[j, p]
            chol[i, j] = t / piv
    return ok


@kernel(fastmath=FIT_MATH, error_model="numpy")
def fit_normal(z, k, parent, var, gidx, mon, mom, chol, y, c):
    """Normal-equation fit of the numpy path (constant monomial last) into ``c``."""
    nm, n2 = gidx.shape[0], parent.shape[0]
    monomials_into(mon, z, k, n2, parent, var, 0)
    mom[0] = k
    for a in range(1, n2):
        ma = mon[a]
        t = 0.0
        for m in range(k):
            t += ma[m]
        mom[a] = t
    moment_cholesky(mom, gidx, nm, chol)
    # G y = e_last: L w = e_last gives w = e_last / L_ll, then Lᵀ y = w
    y[nm - 1] = 1.0 / chol[nm - 1, nm - 1] ** 2
    for i in range(nm - 2, -1, -1):
        t = 0.0
        for p in range(i + 1, nm):
            t += chol[p, i] * y[p]
        y[i] = -t / chol[i, i]
    for m in range(k):
        c[m] = y[nm - 1]
    for a in range(nm - 1):
        ya = y[a]
        ma = mon[a + 1]
        for m in range(k):
            c[m] += ma[m] * ya


@numba.njit(inline="always")
def householder(vt, k, ncols, nref, cnorm, tau, rdiag):
    """Householder QR of V (k × ncols) stored transposed in ``vt`` (one contiguous row per
    column): the first ``nref`` columns are reduced and the reflectors applied to all.
    Afterwards vt[j, j:] holds reflector j (its first entry v₀ explicit), vt[c, j] = R[j, c]
    for j < c, ``rdiag`` the diagonal of R, ``cnorm`` the norms of the reduced columns.
    Returns min_j |R_jj| / ‖V_j‖ (below :data:`~sphpetsc.fit.constants.RANK`: V is rank
    deficient, c is not unique)."""
    for a in range(nref):
        va = vt[a]
        t = 0.0
        for m in range(k):
            t += va[m] * va[m]
        cnorm[a] = np.sqrt(t)
    worst = np.inf
    # 1-d row slices: LLVM then sees unit-stride loops it can vectorise (4× faster)
    for j in range(nref):
        vj = vt[j, j:]
        n = vj.shape[0]
        t = 0.0
        for i in range(n):
            t += vj[i] * vj[i]
        nrm = np.sqrt(t)
        worst = min(worst, nrm / cnorm[j])
        x0 = vj[0]
        v0 = x0 + nrm if x0 >= 0.0 else x0 - nrm  # v = x + sign(x₀)‖x‖ e₁
        rdiag[j] = -nrm if x0 >= 0.0 else nrm
        vj[0] = v0
        tj = 1.0 / (nrm * abs(v0))  # 2 / vᵀv
        tau[j] = tj
        for col in range(j + 1, ncols):
            vc = vt[col, j:]
            t = 0.0
            for i in range(n):
                t += vj[i] * vc[i]
            t *= tj
            for i in range(n):
                vc[i] -= t * vj[i]
    return worst


@numba.njit(inline="always")
def apply_q(vt, tau, nref, c):
    """c ← H₀ ⋯ H_(nref−1) c: the reflectors of :func:`householder` applied to c."""
    for j in range(nref - 1, -1, -1):
        vj = vt[j, j:]
        cj = c[j:]
        t = 0.0
        for i in range(vj.shape[0]):
            t += vj[i] * cj[i]
        t *= tau[j]
        for i in range(vj.shape[0]):
            cj[i] -= t * vj[i]


@kernel(fastmath=FIT_MATH, error_model="numpy")
def fit_qr(z, k, nm, parent, var, vt, tau, cnorm, rdiag, c, mon):
    """Householder QR fit: c = Q R⁻ᵀ e_const with the constant column last.

    ``vt`` (nm, k) holds the columns of V (one contiguous row per monomial): the
    non-constant monomials 1 … nm−1 in rows 0 … nm−2, the constant in row nm−1; the
    monomials go to rows 1 … nm−1 of ``mon`` as well (for :func:`exactness_error`: the QR
    overwrites ``vt``). Returns min_j |R_jj| / ‖V_j‖ over all nm columns (the constant's:
    the residual's norm / √k).
    """
    for m in range(k):
        vt[nm - 1, m] = 1.0
    monomials_into(vt, z, k, nm, parent, var, 1)
    monomials_into(mon, z, k, nm, parent, var, 0)
    worst = householder(vt, k, nm, nm - 1, cnorm, tau, rdiag)
    # residual of the constant column: zero its first nm−1 entries, transform back
    rr = 0.0
    for i in range(nm - 1):
        c[i] = 0.0
    for i in range(nm - 1, k):
        c[i] = vt[nm - 1, i]
        rr += c[i] * c[i]
    apply_q(vt, tau, nm - 1, c)
    inv = 1.0 / rr
    for i in range(k):
        c[i] *= inv
    return min(worst, np.sqrt(rr / k))


@kernel(fastmath=FIT_MATH, error_model="numpy")
def exactness_error(k, nm, mon, c):
    """max over the monomials α of the degree of |Σ_m c_m z_m^α − δ_α0|, the monomials in
    rows 1 … nm−1 of ``mon`` (both fits fill them)."""
    err = 0.0
    t = -1.0
    for m in range(k):
        t += c[m]
    err = max(err, abs(t))
    for a in range(1, nm):
        ma = mon[a]
        t = 0.0
        for m in range(k):
            t += c[m] * ma[m]
        err = max(err, abs(t))
    return err


@kernel(fastmath=FIT_MATH, error_model="numpy")
def qr_factor(z, k, nm, parent, var, vt, tau, rdiag, cnorm):
    """Householder QR of the Vandermonde V (k × nm, monomials in the standard order with
    the constant first), stored transposed in ``vt`` (nm, k) (:func:`householder`).
    Returns min_j |R_jj| / ‖V_j‖."""
    for m in range(k):
        vt[0, m] = 1.0
    monomials_into(vt, z, k, nm, parent, var, 0)
    return householder(vt, k, nm, nm, cnorm, tau, rdiag)


@numba.njit(inline="always")
def r_transposed_solve(e, nm, parent, var, vt, rdiag, phi, w):
    """w = R⁻ᵀ φ(e) (nm,) at the scaled point e (d, 1), R from :func:`qr_factor` (φ into
    ``phi`` (nm, 1)): the fit's value at e is (Q [w; 0]) · u."""
    phi[0, 0] = 1.0
    monomials_into(phi, e, 1, nm, parent, var, 0)
    for a in range(nm):  # Rᵀ w = φ (forward substitution; R[b, a] = vt[a, b])
        t = phi[a, 0]
        va = vt[a]
        for b in range(a):
            t -= va[b] * w[b]
        w[a] = t / rdiag[a]


@numba.njit(inline="always")
def r_transposed_solve_many(e, p, nm, parent, var, vt, rdiag, y):
    """Y = R⁻ᵀ Φ (nm, p) at p scaled points e (d, ≥ p) at once, R from
    :func:`qr_factor`: column j of ``y`` is :func:`r_transposed_solve` of point j, each
    step a unit-stride loop over the points (vectorised)."""
    y0 = y[0]
    for j in range(p):
        y0[j] = 1.0
    monomials_into(y, e, p, nm, parent, var, 0)  # Φ
    for a in range(nm):  # Rᵀ Y = Φ, row a of Y after rows 0 … a − 1 (R[b, a] = vt[a, b])
        ya = y[a]
        va = vt[a]
        for b in range(a):
            yb = y[b]
            rba = va[b]
            for j in range(p):
                ya[j] -= rba * yb[j]
        inv = rdiag[a]
        for j in range(p):
            ya[j] /= inv


@kernel(fastmath=FIT_MATH, error_model="numpy")
def qr_evaluate(e, k, nm, parent, var, vt, tau, rdiag, phi, w, c):
    """Coefficients c (k,) of the fitted polynomial's value at the scaled point e (d, 1):
    c = Q R⁻ᵀ φ(e), from the factors of :func:`qr_factor`."""
    r_transposed_solve(e, nm, parent, var, vt, rdiag, phi, w)
    for i in range(nm):
        c[i] = w[i]
    for i in range(nm, k):
        c[i] = 0.0
    apply_q(vt, tau, nm, c)  # Q [w; 0] = H₀ … H_(nm−1) [w; 0]
