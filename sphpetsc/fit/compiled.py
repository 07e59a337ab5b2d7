"""Compiled (numba) kernel of the least-squares stencil: exact k-nearest search and fits.

It computes what :meth:`sphpetsc.fit.interpolation.LeastSquaresInterpolator.around` returns —
for every query point, the k nearest source particles (ties at equal squared distance
broken by global id), the least-squares coefficients and the reach — in one compiled pass
per query, on one thread. The numpy path stays the reference the tests compare against.

Search
    The particles are binned once into square cells (:func:`build_cells`, a counting sort
    in cell order with the coordinates and ids copied in that order). Each query gathers
    the square block of cells that covers a disk of radius r₀ = β·(estimated k-th distance,
    from a summed-area table of the cell counts), keeps the k smallest (d², id) by
    insertion, and certifies the answer: every particle outside the block is farther than
    the block's inner gap, so d_k < gap proves the k are the k nearest of *all* particles.
    When that fails the block is regrown to d_k (or doubled while it holds fewer than k).
    Squared distances are computed as (p_x − q_x)² + (p_y − q_y)², in that order and
    without contraction, so they carry the same bits as the numpy path's. The k are
    returned in (d², id) order, which is independent of how particles are stored.
Fit (z = (p − q)/s, s = d_k)
    degree ≤ 4: the numpy path's normal equations — moments Σ z^α, the Gram matrix with
    the constant monomial last, Cholesky, c = V (VᵀV)⁻¹ e_const;
    degree 5–7: Householder QR of the scaled Vandermonde V (constant column last), so that
    c = Q R⁻ᵀ e_const = q_last / r_last,last: the residual r of fitting the constant by the
    other monomials, c = r / (r·r).
    A stencil with a non-finite coefficient or Σ|c| > 1e6 (nearly collinear neighbours), or
    one that does not reproduce the monomials of its degree (a rank-deficient V, see
    ``_EXACTNESS``), is flagged in ``bad``; :class:`CompiledLeastSquares` turns the first
    one into the same one-line ``ValueError`` as the numpy path.

``cache=True`` stores the machine code under ``__pycache__`` (or ``NUMBA_CACHE_DIR``): the
compile (several seconds) is paid once per machine, not once per run.
"""

from __future__ import annotations

import os
import tempfile
from typing import NamedTuple

import numba
import numpy as np
from numba import njit

from sphpetsc.fit.interpolation import (
    Interpolation,
    _monomial_exponents,
    _monomial_index,
    _not_determined,
    _per_particle,
    _widen_rows,
    grouped_queries,
    n_monomials,
)

__all__ = [
    "MAX_DEGREE",
    "CellList",
    "CompiledLeastSquares",
    "CompiledPerParticle",
    "build_cells",
    "lsq_around",
    "particle_around",
]

MAX_DEGREE = 7


def _writable(path: str) -> bool:
    try:
        os.makedirs(path, exist_ok=True)
    except OSError:
        return False
    return os.access(path, os.W_OK)


def _cache_fallback() -> None:
    """Where neither this package's ``__pycache__`` nor numba's user-wide cache can be
    written (a read-only install without a home), cache under the system's temp dir rather
    than fail at import (numba raises when no cache location is writable)."""
    if numba.config.CACHE_DIR:
        return
    here = os.path.join(os.path.dirname(os.path.abspath(__file__)), "__pycache__")
    if _writable(here):
        return
    from numba.misc.appdirs import AppDirs

    if _writable(AppDirs(appname="numba", appauthor=False).user_cache_dir):
        return
    numba.config.CACHE_DIR = os.path.join(tempfile.gettempdir(), "sphpetsc-numba-cache")


_cache_fallback()
_QR_DEGREE = 5  # from this degree on the fit is a Householder QR (normal equations below)
_OCCUPANCY = 1.0  # mean particles per cell
_BETA = 1.15  # first block radius: β · (estimated k-th neighbour distance)
_LIMIT = 1e6  # Σ|c| above this: a near-singular stencil
# A rank-deficient V (the k nearest on ≤ degree lines of a grid) need not give a large
# Σ|c|: the value at q is then arbitrary, yet may be small, and the normal equations'
# pivots cannot tell it from a merely ill-conditioned fit. What fails is exactness: such c
# cannot reproduce the monomials (Vᵀc = e_const has no solution). So a fit is refused when
# max_α |Σ_m c_m z_m^α − δ_α0| exceeds _EXACTNESS (well-posed fits: ≲ 1e-6 even at
# cond(VᵀV) ~ 1e10; rank-deficient ones: O(1)).
_EXACTNESS = 1e-4
# The QR fits: a column of V whose part orthogonal to the others is below _RANK of its
# norm makes V rank deficient (grid rows: ~1e-16; Halton, degree 7: > 1e-6); then c is not
# unique (two correct solvers may differ by O(1)), so the fit is refused (and widened)
_RANK = 1e-10
# the fits may reassociate and fuse (vectorised sums); never assume finite values: the
# non-finite check must see NaN and inf
_FIT_MATH = {"reassoc", "contract", "arcp"}


class CellList(NamedTuple):
    """Source particles binned into square cells, stored in cell (row-major) order."""

    lo: np.ndarray  #: (2,) lower-left corner of the cell grid
    cell: float  #: cell side
    ncx: int  #: cells per row
    ncy: int  #: rows of cells
    start: np.ndarray  #: (ncx·ncy + 1,) first particle of each cell in the sorted arrays
    x: np.ndarray  #: (n,) x of the particles in cell order
    y: np.ndarray  #: (n,) y in cell order
    ids: np.ndarray  #: (n,) global ids in cell order
    order: np.ndarray  #: (n,) original index of each sorted particle
    sat: np.ndarray  #: (ncy + 1, ncx + 1) summed-area table of the cell counts
    block: int  #: half-width (cells) of the density block of the first-radius estimate
    slack: float  #: rounding allowance of the certified radius


@njit(cache=True)
def _bin(points, cell, lox, loy, ncx, ncy):
    n = points.shape[0]
    key = np.empty(n, dtype=np.int64)
    counts = np.zeros(ncx * ncy + 1, dtype=np.int64)
    for i in range(n):
        cx = int(np.floor((points[i, 0] - lox) / cell))
        cy = int(np.floor((points[i, 1] - loy) / cell))
        cx = min(max(cx, 0), ncx - 1)
        cy = min(max(cy, 0), ncy - 1)
        key[i] = cy * ncx + cx
        counts[key[i] + 1] += 1
    start = np.cumsum(counts)
    fill = start[:-1].copy()
    order = np.empty(n, dtype=np.int64)
    for i in range(n):  # stable counting sort
        order[fill[key[i]]] = i
        fill[key[i]] += 1
    sat = np.zeros((ncy + 1, ncx + 1))
    for cy in range(ncy):
        row = 0.0
        for cx in range(ncx):
            row += start[cy * ncx + cx + 1] - start[cy * ncx + cx]
            sat[cy + 1, cx + 1] = sat[cy, cx + 1] + row
    return start, order, sat


def build_cells(points: np.ndarray, ids: np.ndarray, k: int = 20,
                occupancy: float = _OCCUPANCY) -> CellList:
    """Bin source particles into a :class:`CellList` (once per source set).

    Parameters
    ----------
    points : ndarray, shape (n, 2)
    ids : ndarray of int, shape (n,)
        Global ids (the tie-break at equal distance).
    k : int
        Neighbours wanted (sizes the density block of the first-radius estimate).
    occupancy : float
        Mean particles per cell; it changes only the speed, never a result.
    """
    points = np.ascontiguousarray(points, dtype=np.float64)
    ids = np.ascontiguousarray(ids, dtype=np.int64)
    n = len(points)
    if points.ndim != 2 or points.shape[1] != 2 or n == 0 or ids.shape != (n,):
        raise ValueError(f"build_cells: need points (n, 2) with n > 0 and ids (n,), got "
                         f"{points.shape} and {ids.shape}")
    if not np.isfinite(points).all():
        raise ValueError("build_cells: particle coordinates must be finite")
    lo = points.min(axis=0)
    ext = points.max(axis=0) - lo
    cell = float(np.sqrt(occupancy * ext[0] * ext[1] / n))
    # never more than O(n) cells, even for particles on a line or in one point
    cell = max(cell, float(ext.max()) / (4.0 * n), 1e-300)
    ncx, ncy = int(ext[0] / cell) + 1, int(ext[1] / cell) + 1
    start, order, sat = _bin(points, cell, float(lo[0]), float(lo[1]), ncx, ncy)
    block = max(1, round(float(np.sqrt(k / max(occupancy, 1e-12)))))
    slack = 1e-12 * float(np.abs(points).max() + ext.max())
    return CellList(lo, cell, ncx, ncy, start, np.ascontiguousarray(points[order, 0]),
                    np.ascontiguousarray(points[order, 1]), ids[order], order, sat, block,
                    slack)


# ------------------------------------------------------------------------------ search


@njit(cache=True)
def _first_radius(qx, qy, lox, loy, cell, ncx, ncy, sat, block, k, beta, fallback):
    """β · the k-th neighbour distance estimated from the count in a block of cells."""
    cx = min(max(int(np.floor((qx - lox) / cell)), 0), ncx - 1)
    cy = min(max(int(np.floor((qy - loy) / cell)), 0), ncy - 1)
    x0, x1 = max(cx - block, 0), min(cx + block + 1, ncx)
    y0, y1 = max(cy - block, 0), min(cy + block + 1, ncy)
    count = sat[y1, x1] - sat[y0, x1] - sat[y1, x0] + sat[y0, x0]
    if count <= 0.0:
        return fallback
    area = ((2 * block + 1) * cell) ** 2
    return beta * np.sqrt(k * area / (np.pi * count))


@njit(cache=True, error_model="numpy")
def _knn(qx, qy, r, lox, loy, cell, ncx, ncy, start, sx, sy, sid, k, slack, bd2, bslot):
    """The k nearest sorted particles of (qx, qy) by (d², id): their d² and sorted slots
    into bd2, bslot; ``r`` is the first block radius. Returns the k-th distance."""
    while True:
        cx0 = int(np.floor((qx - r - lox) / cell))
        cx1 = int(np.floor((qx + r - lox) / cell))
        cy0 = int(np.floor((qy - r - loy) / cell))
        cy1 = int(np.floor((qy + r - loy) / cell))
        # the gap: no particle outside the block lies nearer to q than this
        gap = np.inf
        if cx0 > 0:
            gap = min(gap, qx - (lox + cx0 * cell))
        if cx1 < ncx - 1:
            gap = min(gap, lox + (cx1 + 1) * cell - qx)
        if cy0 > 0:
            gap = min(gap, qy - (loy + cy0 * cell))
        if cy1 < ncy - 1:
            gap = min(gap, loy + (cy1 + 1) * cell - qy)
        cx0, cx1 = max(cx0, 0), min(cx1, ncx - 1)
        cy0, cy1 = max(cy0, 0), min(cy1, ncy - 1)
        found = 0
        last = np.inf
        for cy in range(cy0, cy1 + 1):
            base = cy * ncx
            for j in range(start[base + cx0], start[base + cx1 + 1]):
                dx = sx[j] - qx
                dy = sy[j] - qy
                d2 = dx * dx + dy * dy
                if d2 > last:
                    continue
                if d2 == last and sid[j] > sid[bslot[k - 1]]:
                    continue
                if found < k:
                    pos = found
                    found += 1
                else:
                    pos = k - 1
                # insertion: shift the larger (d², id) up by one (ids only read on a tie)
                while pos > 0 and (bd2[pos - 1] > d2 or (bd2[pos - 1] == d2
                                                         and sid[bslot[pos - 1]] > sid[j])):
                    bd2[pos] = bd2[pos - 1]
                    bslot[pos] = bslot[pos - 1]
                    pos -= 1
                bd2[pos] = d2
                bslot[pos] = j
                if found == k:
                    last = bd2[k - 1]
        if found == k:
            dk = np.sqrt(bd2[k - 1])
            if gap == np.inf or dk < gap * (1.0 - 1e-12) - slack:
                return dk
            r = max(dk * (1.0 + 1e-9) + 4.0 * slack, 1.001 * r)
        else:
            r = 2.0 * r + cell


# ------------------------------------------------------------------------------ fits


@njit(cache=True, fastmath=_FIT_MATH, error_model="numpy")
def _fit_normal(zx, zy, k, nm, n2, src, by_y, gidx, mon, mom, chol, y, c):
    """Normal-equation fit of the numpy path (constant monomial last) into ``c``."""
    for m in range(k):
        mon[1, m] = zx[m]
        mon[2, m] = zy[m]
    for a in range(3, n2):  # 1-d row slices: unit-stride loops LLVM vectorises
        ma, ms = mon[a], mon[src[a]]
        z = zy if by_y[a] else zx
        for m in range(k):
            ma[m] = ms[m] * z[m]
    mom[0] = k
    for a in range(1, n2):
        ma = mon[a]
        t = 0.0
        for m in range(k):
            t += ma[m]
        mom[a] = t
    # Cholesky (lower) of G_ab = mom[gidx[a, b]]
    for j in range(nm):
        t = mom[gidx[j, j]]
        for p in range(j):
            t -= chol[j, p] * chol[j, p]
        piv = np.sqrt(t)
        chol[j, j] = piv
        for i in range(j + 1, nm):
            t = mom[gidx[i, j]]
            for p in range(j):
                t -= chol[i, p] * chol[j, p]
            chol[i, j] = t / piv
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


@njit(cache=True, fastmath=_FIT_MATH, error_model="numpy")
def _fit_qr(zx, zy, k, nm, src, by_y, vand, tau, cnorm, c):
    """Householder QR fit: c = Q R⁻ᵀ e_const with the constant column last.

    ``vand`` (nm, k) holds the columns of V (one contiguous row per monomial): the
    non-constant monomials 1 … nm−1 in rows 0 … nm−2, the constant in row nm−1. Returns
    min_j |R_jj| / ‖V_j‖ (below ``_RANK``: V is rank deficient, c is not unique).
    """
    for m in range(k):
        vand[0, m] = zx[m]
        vand[1, m] = zy[m]
        vand[nm - 1, m] = 1.0
    for a in range(3, nm):  # monomial a in row a − 1
        va, vs = vand[a - 1], vand[src[a] - 1]
        z = zy if by_y[a] else zx
        for m in range(k):
            va[m] = vs[m] * z[m]
    for a in range(nm - 1):
        va = vand[a]
        t = 0.0
        for m in range(k):
            t += va[m] * va[m]
        cnorm[a] = np.sqrt(t)
    worst = np.inf
    # 1-d row slices: LLVM then sees unit-stride loops it can vectorise (4× faster)
    for j in range(nm - 1):
        vj = vand[j, j:]
        n = vj.shape[0]
        t = 0.0
        for i in range(n):
            t += vj[i] * vj[i]
        nrm = np.sqrt(t)
        worst = min(worst, nrm / cnorm[j])
        x0 = vj[0]
        v0 = x0 + nrm if x0 >= 0.0 else x0 - nrm  # v = x + sign(x₀)‖x‖ e₁
        vj[0] = v0
        tj = 1.0 / (nrm * abs(v0))  # 2 / vᵀv
        tau[j] = tj
        for col in range(j + 1, nm):
            vc = vand[col, j:]
            t = 0.0
            for i in range(n):
                t += vj[i] * vc[i]
            t *= tj
            for i in range(n):
                vc[i] -= t * vj[i]
    # residual of the constant column: zero its first nm−1 entries, transform back
    rr = 0.0
    for i in range(nm - 1):
        c[i] = 0.0
    for i in range(nm - 1, k):
        c[i] = vand[nm - 1, i]
        rr += c[i] * c[i]
    for j in range(nm - 2, -1, -1):
        vj = vand[j, j:]
        cj = c[j:]
        t = 0.0
        for i in range(vj.shape[0]):
            t += vj[i] * cj[i]
        t *= tau[j]
        for i in range(vj.shape[0]):
            cj[i] -= t * vj[i]
    inv = 1.0 / rr
    for i in range(k):
        c[i] *= inv
    return min(worst, np.sqrt(rr / k))


@njit(cache=True, fastmath=_FIT_MATH, error_model="numpy")
def _exactness_error(zx, zy, k, nm, src, by_y, mon, c, fill):
    """max over the monomials α of the degree of |Σ_m c_m z_m^α − δ_α0| (``mon`` scratch,
    filled here when ``fill``; the normal-equation fit has filled it already)."""
    err = 0.0
    t = -1.0
    for m in range(k):
        t += c[m]
    err = max(err, abs(t))
    if fill:
        for m in range(k):
            mon[1, m] = zx[m]
            mon[2, m] = zy[m]
        for a in range(3, nm):
            ma, ms = mon[a], mon[src[a]]
            z = zy if by_y[a] else zx
            for m in range(k):
                ma[m] = ms[m] * z[m]
    for a in range(1, nm):
        ma = mon[a]
        t = 0.0
        for m in range(k):
            t += c[m] * ma[m]
        err = max(err, abs(t))
    return err


@njit(cache=True, error_model="numpy")
def _fit_one(qx, qy, degree, k, lox, loy, cell, ncx, ncy, start, sx, sy, sid, sat, block,
             slack, beta, fallback, src, by_y, gidx, bd2, bslot, zx, zy, c, mon, mom, chol,
             y, vand, tau, cnorm):
    """The k nearest of (qx, qy) (sorted slots in ``bslot``) and the coefficients ``c`` of
    their fit; returns (d_k, exactness error, bad). Widening's refits call it; the hot
    loops of :func:`_around` and :func:`_rows_per_node` have its body written out."""
    nm = (degree + 1) * (degree + 2) // 2
    n2 = (2 * degree + 1) * (2 * degree + 2) // 2
    r0 = _first_radius(qx, qy, lox, loy, cell, ncx, ncy, sat, block, k, beta, fallback)
    dk = _knn(qx, qy, r0, lox, loy, cell, ncx, ncy, start, sx, sy, sid, k, slack, bd2, bslot)
    for m in range(k):
        j = bslot[m]
        zx[m] = (sx[j] - qx) / dk  # p − q as in the search: the same bits
        zy[m] = (sy[j] - qy) / dk
    rank = np.inf
    if degree < _QR_DEGREE:
        _fit_normal(zx, zy, k, nm, n2, src, by_y, gidx, mon, mom, chol, y, c)
    else:
        rank = _fit_qr(zx, zy, k, nm, src, by_y, vand, tau, cnorm, c)
    exact = _exactness_error(zx, zy, k, nm, src, by_y, mon, c, degree >= _QR_DEGREE)
    total = 0.0
    for m in range(k):
        total += abs(c[m])
    bad = not (total <= _LIMIT and exact <= _EXACTNESS and rank > _RANK)  # NaN too
    return dk, exact, bad


@njit(cache=True, error_model="numpy")
def _scratch(degree, k):
    nm = (degree + 1) * (degree + 2) // 2
    n2 = (2 * degree + 1) * (2 * degree + 2) // 2
    return (np.empty(k), np.empty(k, dtype=np.int64), np.empty(k), np.empty(k), np.empty(k),
            np.empty((n2, k)), np.empty(n2), np.empty((nm, nm)), np.empty(nm),
            np.empty((nm, k)), np.empty(nm), np.empty(nm))


@njit(cache=True, error_model="numpy")
def _around(qs, valid, degree, k, lox, loy, cell, ncx, ncy, start, sx, sy, sid, order, sat,
            block, slack, beta, fallback, src, by_y, gidx, out_idx, out_coef, out_reach,
            out_bad, out_err):
    """All queries of ``qs`` (M, P, 2) with ``valid``; flags near-singular fits in out_bad."""
    nm = (degree + 1) * (degree + 2) // 2
    n2 = (2 * degree + 1) * (2 * degree + 2) // 2
    bd2, bslot, zx, zy, c, mon, mom, chol, y, vand, tau, cnorm = _scratch(degree, k)
    row = 0
    for i in range(qs.shape[0]):
        for j in range(qs.shape[1]):
            if not valid[i, j]:
                continue
            # _fit_one's body, written out: calling it (its many array arguments) cost
            # ~15 % of the whole loop
            qx, qy = qs[i, j, 0], qs[i, j, 1]
            r0 = _first_radius(qx, qy, lox, loy, cell, ncx, ncy, sat, block, k, beta,
                               fallback)
            dk = _knn(qx, qy, r0, lox, loy, cell, ncx, ncy, start, sx, sy, sid, k, slack,
                      bd2, bslot)
            out_reach[row] = dk
            for m in range(k):
                jj = bslot[m]
                out_idx[row, m] = order[jj]
                zx[m] = (sx[jj] - qx) / dk  # p − q as in the search: the same bits
                zy[m] = (sy[jj] - qy) / dk
            rank = np.inf
            if degree < _QR_DEGREE:
                _fit_normal(zx, zy, k, nm, n2, src, by_y, gidx, mon, mom, chol, y, c)
            else:
                rank = _fit_qr(zx, zy, k, nm, src, by_y, vand, tau, cnorm, c)
            exact = _exactness_error(zx, zy, k, nm, src, by_y, mon, c, degree >= _QR_DEGREE)
            total = 0.0
            for m in range(k):
                out_coef[row, m] = c[m]
                total += abs(c[m])
            out_bad[row] = not (total <= _LIMIT and exact <= _EXACTNESS
                                and rank > _RANK)  # NaN too
            out_err[row] = exact
            row += 1


@njit(cache=True, error_model="numpy")
def _rows_per_node(rows, xr, qs, valid, w, diag, scale, drop, widen, is_bnd, gvals, degree,
                   k, lox, loy, cell, ncx, ncy, start, sx, sy, sid, order, sat, block, slack, beta,
                   fallback, src, by_y, gidx, slot, out_cnt, out_col, out_val, out_rhs,
                   out_reach):
    """Rows of −Δ_h from one fit per valid node, merged in place (see
    :meth:`CompiledLeastSquares.assemble_chunk`). ``slot`` (n + 1,) is −1 on entry and on
    return. A node whose k nearest do not determine the fit is refitted to its ⌈1.5 k'⌉
    nearest until they do (``widen``, as :meth:`CompiledLeastSquares._widened`). Returns
    (rows done, entries written): it stops before a row with a node no fit determines (or
    any such node without ``widen``); the caller's general path then raises."""
    nm = (degree + 1) * (degree + 2) // 2
    n2 = (2 * degree + 1) * (2 * degree + 2) // 2
    bd2, bslot, zx, zy, c, mon, mom, chol, y, vand, tau, cnorm = _scratch(degree, k)
    nq = qs.shape[1]
    n = sx.shape[0]
    ucol = np.empty(nq * k + 1, dtype=np.int64)
    usum = np.empty(nq * k + 1)
    nnz = 0
    for i in range(qs.shape[0]):
        u = 0
        bsum = 0.0
        rmax = 0.0
        for j in range(nq):
            if not valid[i, j]:
                continue
            qx, qy = qs[i, j, 0], qs[i, j, 1]
            # _fit_one's body, written out (as in _around)
            r0 = _first_radius(qx, qy, lox, loy, cell, ncx, ncy, sat, block, k, beta,
                               fallback)
            dk = _knn(qx, qy, r0, lox, loy, cell, ncx, ncy, start, sx, sy, sid, k, slack,
                      bd2, bslot)
            for m in range(k):
                jj = bslot[m]
                zx[m] = (sx[jj] - qx) / dk
                zy[m] = (sy[jj] - qy) / dk
            rank = np.inf
            if degree < _QR_DEGREE:
                _fit_normal(zx, zy, k, nm, n2, src, by_y, gidx, mon, mom, chol, y, c)
            else:
                rank = _fit_qr(zx, zy, k, nm, src, by_y, vand, tau, cnorm, c)
            exact = _exactness_error(zx, zy, k, nm, src, by_y, mon, c, degree >= _QR_DEGREE)
            total = 0.0
            for m in range(k):
                total += abs(c[m])
            bad = not (total <= _LIMIT and exact <= _EXACTNESS and rank > _RANK)
            kk, cc, bs = k, c, bslot
            while bad and widen and kk < n:  # refit to the ⌈1.5 k'⌉ nearest, as _widened
                kk = min(n, -(-3 * kk // 2))
                wd2, bs, wzx, wzy, cc, wmon, wmom, wchol, wy, wvand, wtau, wcnorm = \
                    _scratch(degree, kk)
                dk, _, bad = _fit_one(qx, qy, degree, kk, lox, loy, cell, ncx, ncy, start,
                                      sx, sy, sid, sat, block, slack, beta, fallback, src,
                                      by_y, gidx, wd2, bs, wzx, wzy, cc, wmon, wmom, wchol,
                                      wy, wvand, wtau, wcnorm)
            if bad:  # not determined even by all: the general path raises
                for a in range(u):
                    slot[ucol[a]] = -1
                return i, nnz
            rmax = max(rmax, dk + np.hypot(qx - xr[i, 0], qy - xr[i, 1]))
            wij = -w[i, j]
            if kk > k:  # the entries of this node may outnumber the buffers
                need = u + (nq - j) * kk + 1
                if need > len(ucol):
                    ucol2 = np.empty(need, dtype=np.int64)
                    usum2 = np.empty(need)
                    ucol2[:u] = ucol[:u]
                    usum2[:u] = usum[:u]
                    ucol, usum = ucol2, usum2
            for m in range(kk):  # node by node, neighbour by neighbour: the numpy order
                col = order[bs[m]]
                v = cc[m] * wij
                if is_bnd[col]:
                    bsum += v * gvals[col]
                elif slot[col] < 0:
                    slot[col] = u
                    ucol[u] = col
                    usum[u] = v
                    u += 1
                else:
                    usum[slot[col]] += v
        col = rows[i]  # the diagonal, last
        if slot[col] < 0:
            slot[col] = u
            ucol[u] = col
            usum[u] = diag[i]
            u += 1
        else:
            usum[slot[col]] += diag[i]
        for a in range(u):
            slot[ucol[a]] = -1
        if nnz + u > out_col.shape[0]:  # (widened rows) out of room: the rest to the caller
            return i, nnz
        for a in range(1, u):  # insertion sort by column (u ~ 50 unique columns)
            cc, vv = ucol[a], usum[a]
            b = a
            while b > 0 and ucol[b - 1] > cc:
                ucol[b] = ucol[b - 1]
                usum[b] = usum[b - 1]
                b -= 1
            ucol[b] = cc
            usum[b] = vv
        cnt = 0
        for a in range(u):
            v = usum[a] * scale[i]
            if v != 0.0 or not drop:  # exact zeros of scaled rows dropped, as in numpy
                out_col[nnz] = ucol[a]
                out_val[nnz] = v
                nnz += 1
                cnt += 1
        out_cnt[i] = cnt
        out_rhs[i] = bsum
        out_reach[i] = rmax
    return qs.shape[0], nnz


def _recurrence(degree: int):
    """For each monomial a (by degree, x^d … y^d) of degree ≤ 2·degree: the monomial one
    degree lower that times x (or y, where ``by_y``) gives it — the numpy path's order."""
    n2 = n_monomials(2 * degree)
    src = np.zeros(n2, dtype=np.int64)
    by_y = np.zeros(n2, dtype=np.bool_)
    start = 1
    for d in range(1, 2 * degree + 1):
        prev = start - d  # the first monomial of degree d − 1
        for i in range(d):
            src[start + i] = prev + i
        src[start + d] = prev + d - 1
        by_y[start + d] = True
        start += d + 1
    return src, by_y


def _gram_index(degree: int) -> np.ndarray:
    """gidx[a, b]: the moment of monomials a·b in the basis (x, y, x², …, 1)."""
    nm = n_monomials(degree)
    exps = _monomial_exponents(degree)
    basis = np.r_[1:nm, 0]
    sums = exps[basis][:, None, :] + exps[basis][None, :, :]
    return np.array([[_monomial_index(a, b) for a, b in row] for row in sums], dtype=np.int64)


def lsq_around(cells: CellList, degree: int, k: int, q: np.ndarray,
               valid: np.ndarray | None = None, beta: float = _BETA,
               return_error: bool = False):
    """k nearest neighbours and least-squares coefficients of query points.

    Parameters
    ----------
    cells : CellList
        The source particles (:func:`build_cells`); at least ``k`` of them.
    degree : int
        Total degree of the fit, 1 … 7 (normal equations up to 4, Householder QR above).
    k : int
        Neighbours per query, ≥ the number of monomials of ``degree``.
    q : ndarray, shape (M, P, 2)
        Query points (P per centre; any (…, 2) shape is taken row-major).
    valid : ndarray of bool, shape (M, P), optional
        The queries wanted (all if omitted).
    beta : float
        First block radius over the estimated k-th distance (speed only).
    return_error : bool
        Also return each fit's exactness error max_α |Σ_m c_m z_m^α − δ_α0| (Q,).

    Returns
    -------
    indices : ndarray of int64, shape (Q, k)
        Original indices of the k nearest of each valid query, in (d², id) order.
    coefficients : ndarray, shape (Q, k)
    reach : ndarray, shape (Q,)
        Distance of the k-th neighbour.
    bad : ndarray of bool, shape (Q,)
        Near-singular stencils: a non-finite coefficient, Σ|c| > 1e6, or a fit that does
        not reproduce its monomials to 1e-4 (rank-deficient V; the coefficients are
        meaningless).
    """
    if isinstance(degree, bool) or degree not in range(1, MAX_DEGREE + 1):
        raise ValueError(f"lsq degree must be an integer 1 … {MAX_DEGREE}, got {degree!r}")
    if not n_monomials(degree) <= k <= len(cells.x):
        raise ValueError(f"lsq_around: k = {k} must lie between the number of monomials "
                         f"({n_monomials(degree)}) and the number of particles ({len(cells.x)})")
    q = np.asarray(q, dtype=np.float64)
    if q.ndim != 3:
        q = q.reshape(-1, 1, 2)
    q = np.ascontiguousarray(q)
    valid = (np.ones(q.shape[:2], dtype=np.bool_) if valid is None
             else np.ascontiguousarray(valid, dtype=np.bool_).reshape(q.shape[:2]))
    nq = int(valid.sum())
    indices = np.empty((nq, k), dtype=np.int64)
    coefs = np.empty((nq, k))
    reach = np.empty(nq)
    bad = np.empty(nq, dtype=np.bool_)
    err = np.empty(nq)
    src, by_y = _recurrence(degree)
    gidx = _gram_index(degree)
    n = len(cells.x)
    # first radius where the density block is empty: the global mean spacing's estimate
    span = cells.cell * max(cells.ncx, cells.ncy)
    fallback = beta * span * np.sqrt(k / (np.pi * n)) + cells.cell
    _around(q, valid, int(degree), int(k), float(cells.lo[0]), float(cells.lo[1]),
                  float(cells.cell), int(cells.ncx), int(cells.ncy), cells.start, cells.x,
                  cells.y, cells.ids, cells.order, cells.sat, int(cells.block),
                  float(cells.slack), float(beta), float(fallback), src, by_y, gidx,
                  indices, coefs, reach, bad, err)
    if return_error:
        return indices, coefs, reach, bad, err
    return indices, coefs, reach, bad


@njit(cache=True, fastmath=_FIT_MATH, error_model="numpy")
def _qr_factor(zx, zy, k, nm, src, by_y, vt, tau, rdiag, cnorm):
    """Householder QR of the Vandermonde V (k × nm, monomials in the standard order with
    the constant first), stored transposed in ``vt`` (nm, k): afterwards vt[j, j:] holds
    reflector j (its first entry v₀ explicit), vt[c, j] = R[j, c] for j < c, rdiag the
    diagonal of R, cnorm the column norms of V. Returns min_j |R_jj| / ‖V_j‖."""
    for m in range(k):
        vt[0, m] = 1.0
        vt[1, m] = zx[m]
        vt[2, m] = zy[m]
    for a in range(3, nm):
        va, vs = vt[a], vt[src[a]]
        z = zy if by_y[a] else zx
        for m in range(k):
            va[m] = vs[m] * z[m]
    for a in range(nm):
        t = 0.0
        va = vt[a]
        for m in range(k):
            t += va[m] * va[m]
        cnorm[a] = np.sqrt(t)
    worst = np.inf
    for j in range(nm):
        vj = vt[j, j:]
        n = vj.shape[0]
        t = 0.0
        for i in range(n):
            t += vj[i] * vj[i]
        nrm = np.sqrt(t)
        x0 = vj[0]
        v0 = x0 + nrm if x0 >= 0.0 else x0 - nrm
        rdiag[j] = -nrm if x0 >= 0.0 else nrm
        worst = min(worst, nrm / cnorm[j])
        vj[0] = v0
        tj = 1.0 / (nrm * abs(v0))
        tau[j] = tj
        for col in range(j + 1, nm):
            vc = vt[col, j:]
            t = 0.0
            for i in range(n):
                t += vj[i] * vc[i]
            t *= tj
            for i in range(n):
                vc[i] -= t * vj[i]
    return worst


@njit(cache=True, fastmath=_FIT_MATH, error_model="numpy")
def _qr_evaluate(ex, ey, k, nm, src, by_y, vt, tau, rdiag, phi, w, c):
    """Coefficients c (k,) of the fitted polynomial's value at the scaled point (ex, ey):
    c = Q R⁻ᵀ φ(e), from the factors of :func:`_qr_factor`."""
    phi[0] = 1.0
    phi[1] = ex
    phi[2] = ey
    for a in range(3, nm):
        phi[a] = phi[src[a]] * (ey if by_y[a] else ex)
    for a in range(nm):  # Rᵀ w = φ (forward substitution; R[b, a] = vt[a, b])
        t = phi[a]
        va = vt[a]
        for b in range(a):
            t -= va[b] * w[b]
        w[a] = t / rdiag[a]
    for i in range(nm):
        c[i] = w[i]
    for i in range(nm, k):
        c[i] = 0.0
    for j in range(nm - 1, -1, -1):  # Q [w; 0] = H₀ … H_(nm−1) [w; 0]
        vj = vt[j, j:]
        cj = c[j:]
        t = 0.0
        for i in range(vj.shape[0]):
            t += vj[i] * cj[i]
        t *= tau[j]
        for i in range(vj.shape[0]):
            cj[i] -= t * vj[i]


@njit(cache=True, error_model="numpy")
def _around_particle(centres, qs, valid, degree, k, lox, loy, cell, ncx, ncy, start, sx, sy,
                     sid, order, sat, block, slack, beta, fallback, src, by_y, lebesgue,
                     out_idx, out_coef, out_reach, out_bad):
    """One fit per centre (its k nearest), evaluated at each of its valid queries.

    Row r of the outputs is the r-th valid query (row-major). ``out_bad[i]`` (per centre):
    1 = V rank deficient or a coefficient sum above the limit, 2 = the fit's disk
    (radius d_k) does not cover the centre's queries, 3 = a coefficient sum (the Lebesgue
    constant) above ``lebesgue`` (coefficients still written); 0 = fine."""
    nm = (degree + 1) * (degree + 2) // 2
    bd2 = np.empty(k)
    bslot = np.empty(k, dtype=np.int64)
    zx = np.empty(k)
    zy = np.empty(k)
    c = np.empty(k)
    vt = np.empty((nm, k))
    tau = np.empty(nm)
    rdiag = np.empty(nm)
    cnorm = np.empty(nm)
    phi = np.empty(nm)
    w = np.empty(nm)
    row = 0
    for i in range(qs.shape[0]):
        out_bad[i] = 0
        first = row
        rmax = 0.0
        for j in range(qs.shape[1]):
            if valid[i, j]:
                ox = qs[i, j, 0] - centres[i, 0]
                oy = qs[i, j, 1] - centres[i, 1]
                rmax = max(rmax, np.sqrt(ox * ox + oy * oy))
                row += 1
        if row == first:
            continue
        cx, cy = centres[i, 0], centres[i, 1]
        r0 = _first_radius(cx, cy, lox, loy, cell, ncx, ncy, sat, block, k, beta, fallback)
        dk = _knn(cx, cy, r0, lox, loy, cell, ncx, ncy, start, sx, sy, sid, k, slack, bd2,
                  bslot)
        for m in range(k):
            s = bslot[m]
            zx[m] = (sx[s] - cx) / dk
            zy[m] = (sy[s] - cy) / dk
        worst = _qr_factor(zx, zy, k, nm, src, by_y, vt, tau, rdiag, cnorm)
        if not worst > _RANK:  # NaN too
            out_bad[i] = 1
        elif dk < rmax:
            out_bad[i] = 2
        r = first
        for j in range(qs.shape[1]):
            if not valid[i, j]:
                continue
            ox = qs[i, j, 0] - cx
            oy = qs[i, j, 1] - cy
            for m in range(k):
                out_idx[r, m] = order[bslot[m]]
            out_reach[r] = dk + np.sqrt(ox * ox + oy * oy)
            if out_bad[i] == 0 or out_bad[i] == 3:
                _qr_evaluate(ox / dk, oy / dk, k, nm, src, by_y, vt, tau, rdiag, phi, w, c)
                total = 0.0
                for m in range(k):
                    out_coef[r, m] = c[m]
                    total += abs(c[m])
                if not total <= _LIMIT:
                    out_bad[i] = 1
                elif total > lebesgue:
                    out_bad[i] = 3
            r += 1


def _kernel_args(cells: CellList, degree: int, k: int, beta: float):
    """The cell list, the first-radius fallback and the monomial recurrence as the kernels
    take them."""
    n = len(cells.x)
    # first radius where the density block is empty: the global mean spacing's estimate
    span = cells.cell * max(cells.ncx, cells.ncy)
    fallback = beta * span * np.sqrt(k / (np.pi * n)) + cells.cell
    src, by_y = _recurrence(degree)
    return (float(cells.lo[0]), float(cells.lo[1]), float(cells.cell), int(cells.ncx),
            int(cells.ncy), cells.start, cells.x, cells.y, cells.ids, cells.order, cells.sat,
            int(cells.block), float(cells.slack), float(beta), float(fallback), src, by_y)


def particle_around(cells: CellList, degree: int, k: int, centres: np.ndarray, q: np.ndarray,
                    valid: np.ndarray | None = None, beta: float = _BETA,
                    lebesgue: float = np.inf):
    """One least-squares fit per centre, evaluated at that centre's query points.

    Parameters
    ----------
    cells : CellList
        The source particles; at least ``k`` of them.
    degree, k : int
        Degree of the fit (1 … 7, always Householder QR) and neighbours of each centre.
    centres : ndarray, shape (M, 2)
    q : ndarray, shape (M, P, 2)
        The query points of each centre.
    valid : ndarray of bool, shape (M, P), optional

    Returns
    -------
    indices, coefficients : ndarray, shape (Q, k)
        Per valid query (row-major): the centre's k nearest in (d², id) order and the
        coefficients of the fit's value at the query.
    reach : ndarray, shape (Q,)
        d_k of the centre plus the query's distance from it.
    bad : ndarray of int8, shape (M,)
        Per centre: 1 not determined (V rank deficient, or Σ|c| > 1e6), 2 the fit's disk
        does not cover the queries (d_k below the farthest query's distance), 3 Σ|c| above
        ``lebesgue`` at a query, 0 fine.
    """
    if isinstance(degree, bool) or degree not in range(1, MAX_DEGREE + 1):
        raise ValueError(f"lsqp degree must be an integer 1 … {MAX_DEGREE}, got {degree!r}")
    if not n_monomials(degree) <= k <= len(cells.x):
        raise ValueError(f"particle_around: k = {k} must lie between the number of monomials "
                         f"({n_monomials(degree)}) and the number of particles ({len(cells.x)})")
    centres, q, valid = grouped_queries(centres, q, valid)
    nq = int(valid.sum())
    indices = np.empty((nq, k), dtype=np.int64)
    coefs = np.zeros((nq, k))
    reach = np.empty(nq)
    bad = np.empty(len(centres), dtype=np.int8)
    _around_particle(centres, q, valid, int(degree), int(k),
                     *_kernel_args(cells, degree, k, beta), float(lebesgue), indices, coefs,
                     reach, bad)
    return indices, coefs, reach, bad


class CompiledLeastSquares:
    """The least-squares rule ``lsq`` through the compiled kernel: a drop-in for
    :class:`~sphpetsc.fit.interpolation.LeastSquaresInterpolator` (``__call__``, ``around``,
    the same widening rule).

    Parameters
    ----------
    points : ndarray, shape (n, 2)
    ids : ndarray of int, shape (n,)
    degree : int
        1 … 7.
    k : int
        Neighbours per query, ≥ (degree + 1)(degree + 2)/2.
    widen : bool, optional
        Refit a query whose k nearest do not determine the polynomial to its ⌈1.5 k'⌉
        nearest until one does (default: from degree 5 on, as the numpy path); without it
        such a query raises ``ValueError``.
    """

    name = "lsq"
    search_seconds = 0.0

    def __init__(self, points: np.ndarray, ids: np.ndarray, degree: int = 3, k: int = 20,
                 widen: bool | None = None):
        if isinstance(degree, bool) or degree not in range(1, MAX_DEGREE + 1):
            raise ValueError(f"{self.name} degree must be an integer 1 … {MAX_DEGREE}, "
                             f"got {degree!r}")
        nm = n_monomials(degree)
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < nm:
            raise ValueError(
                f"{self.name} neighbours must be an integer ≥ {nm} (the number of monomials "
                f"of degree {degree}); got {k!r}. Typical: 12 for degree 2, 20 for degree 3"
            )
        if len(points) < k:
            raise ValueError(f"{self.name} interpolation needs at least {k} particles, "
                             f"got {len(points)}")
        self.degree, self.k = int(degree), int(k)
        self.widen = degree >= _QR_DEGREE if widen is None else bool(widen)
        # the cell index is built here, inside the caller's "neighbour search" stage; the
        # queries are fused with the fits, so they count as stencil: ``search_seconds`` (the
        # search time spent *inside* the stencil stage) stays 0
        self.cells = build_cells(points, ids, self.k)
        self._gidx = _gram_index(self.degree)

    def __call__(self, q: np.ndarray) -> Interpolation:
        q = np.asarray(q, dtype=float).reshape(-1, 2)
        return self.around(q, q[:, None, :])

    def around(self, centres: np.ndarray, q: np.ndarray, valid: np.ndarray | None = None
               ) -> Interpolation:
        """The interpolation of ``q[valid]`` (row-major), as the numpy path's ``around``.

        ``centres`` only gives the grouping's shape: each query's search is its own.
        """
        centres = np.asarray(centres, dtype=float).reshape(-1, 2)
        q = np.asarray(q, dtype=float).reshape(len(centres), -1, 2)
        idx, coef, reach, bad = lsq_around(self.cells, self.degree, self.k, q, valid)
        if bad.any():
            qv = q.reshape(-1, 2) if valid is None else q[np.asarray(valid, dtype=bool)]
            if not self.widen:
                raise _not_determined(self.name, self.k, self.degree, qv[np.argmax(bad)])
            pos = np.flatnonzero(bad)
            idx, coef, reach = _widen_rows(idx, coef, reach, pos, *self._widened(qv[pos]))
        return Interpolation(idx, coef, reach)

    def assemble_chunk(self, rows: np.ndarray, xr: np.ndarray, q: np.ndarray,
                       valid: np.ndarray, w: np.ndarray, diag: np.ndarray,
                       scale: np.ndarray | None, is_bnd: np.ndarray, gvals: np.ndarray):
        """Rows of −Δ_h for one chunk in one compiled pass: per valid node the k nearest
        and their fit, times −w_ij, merged into sorted unique columns with the diagonal
        Σ_j w_ij; boundary columns go to the right-hand side.

        It gives what :func:`sphpetsc.discretisation.stencil.assemble_rows`'s general path builds
        from
        :meth:`around` (same sums in the same order), without its temporaries.

        Parameters
        ----------
        rows : ndarray of int, shape (m,)
            Particle index of each row (its diagonal column).
        xr : ndarray, shape (m, 2)
            The rows' particles.
        q : ndarray, shape (m, P, 2)
            Quadrature nodes of each row.
        valid : ndarray of bool, shape (m, P)
            Nodes that take the fit (the others lie on ∂D).
        w : ndarray, shape (m, P)
            Node weights w_ij.
        diag : ndarray, shape (m,)
            Σ_j w_ij (the diagonal before the self-coefficients).
        scale : ndarray, shape (m,), or None
            Row factors (exact zeros are then dropped), or None for unscaled rows.
        is_bnd, gvals : ndarray, shape (n + 1,)
            Known-value columns and their values.

        Returns
        -------
        done : int
            Rows assembled: all m, or the rows before the first one with a node that no
            fit determines (widened as :meth:`around` does, up to all particles; without
            ``widen`` the first undetermined one), for the caller's general path to
            report.
        counts (done,), columns int32 (nnz,), values (nnz,), rhs (done,), reach (done,)
            The rows' CSR entries; ``rhs`` is Σ over boundary columns of −w c g (to
            subtract from b), ``reach`` the largest d_k + |x_ij − x_i|.
        """
        m = valid.shape[0]
        if getattr(self, "_slot", None) is None or len(self._slot) != len(gvals):
            self._slot = np.full(len(gvals), -1, dtype=np.int64)
        nmax = int(np.count_nonzero(valid)) * self.k + m
        counts = np.empty(m, dtype=np.int64)
        cols = np.empty(nmax, dtype=np.int32)
        vals = np.empty(nmax)
        rhs = np.empty(m)
        reach = np.empty(m)
        drop = scale is not None
        scale = np.ones(m) if scale is None else np.ascontiguousarray(scale, dtype=float)
        args = _kernel_args(self.cells, self.degree, self.k, _BETA)
        done, nnz = _rows_per_node(np.ascontiguousarray(rows, dtype=np.int64),
                             np.ascontiguousarray(xr, dtype=float),
                             np.ascontiguousarray(q, dtype=float),
                             np.ascontiguousarray(valid, dtype=np.bool_),
                             np.ascontiguousarray(w, dtype=float),
                             np.ascontiguousarray(diag, dtype=float), scale, drop,
                             self.widen,
                             np.ascontiguousarray(is_bnd, dtype=np.bool_),
                             np.ascontiguousarray(gvals, dtype=float), self.degree, self.k,
                             *args, self._gidx, self._slot,
                             counts, cols, vals, rhs, reach)
        return done, counts[:done], cols[:nnz], vals[:nnz], rhs[:done], reach[:done]

    def _widened(self, q: np.ndarray):
        """Fits of ``q`` to ever more neighbours (⌈1.5 k'⌉) until each is determined."""
        n = len(self.cells.x)
        k = self.k
        out = None
        todo = np.arange(len(q))
        while len(todo):
            k = min(n, -(-3 * k // 2))
            idx, coef, reach, bad = lsq_around(self.cells, self.degree, k, q[todo])
            if bad.any() and k == n:
                raise _not_determined(self.name, k, self.degree, q[todo[np.argmax(bad)]])
            done = ~bad
            if out is None:  # the first round: every query, the bad ones redone below
                out = (idx, coef, reach)
            else:
                out = _widen_rows(*out, todo[done], idx[done], coef[done], reach[done])
            todo = todo[bad]
        return out


class CompiledPerParticle(CompiledLeastSquares):
    """The rule ``lsqp`` through the compiled kernel: one fit per centre over its k nearest,
    evaluated at every query of that centre (:func:`particle_around`) and anchored at the
    centre's particle like the numpy path; a drop-in for
    :class:`~sphpetsc.fit.interpolation.PerParticleLeastSquares`.

    A centre whose k nearest do not determine the polynomial, or whose fit disk (radius
    d_k) does not reach its farthest query, is refitted to its ⌈1.5 k'⌉ nearest until both
    hold (``widen``, default on; off: ``ValueError``).
    """

    name = "lsqp"
    #: every node of a row gets the same neighbour list (the stencil merges them)
    shared_rows = True
    assemble_chunk = None  # the per-node kernel does not apply

    def __init__(self, points: np.ndarray, ids: np.ndarray, degree: int = 3, k: int = 20,
                 widen: bool | None = True, anchor: bool = False, lebesgue: float = np.inf):
        super().__init__(points, ids, degree, k, True if widen is None else widen)
        self.lebesgue = float(lebesgue)
        self.points = np.asarray(points, dtype=float)
        self.anchor = bool(anchor)
        self.name = "lsqpa" if anchor else "lsqp"

    def around(self, centres: np.ndarray, q: np.ndarray, valid: np.ndarray | None = None
               ) -> Interpolation:
        """The interpolation of ``q[valid]`` (row-major), one fit per row of ``centres``."""
        centres, q, valid = grouped_queries(centres, q, valid)

        def fit(k, c, qc, vc):
            return particle_around(self.cells, self.degree, k, c, qc, vc,
                                   lebesgue=self.lebesgue)

        return _per_particle(fit, self.points, centres, q, valid, self.k, self.widen,
                             self.name, self.degree, self.anchor)
