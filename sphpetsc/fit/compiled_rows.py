"""The compiled (numba) whole-row kernel of the per-node rule: rows of −Δ_h in one pass.

Per valid quadrature node the k nearest and their fit
(:func:`~sphpetsc.fit.compiled_kernels.fit_nodes`, a row at a time; widened where not
determined), times −w_ij, are merged into the row's sorted unique
columns with the diagonal Σ_j w_ij; boundary columns go to the right-hand side. It gives
what :func:`sphpetsc.discretisation.stencil.assemble_rows`'s general path builds from the
interpolation (the same sums in the same order), without its temporaries.
"""

from __future__ import annotations

import numba
import numpy as np

from sphpetsc.fit.compiled_fits import scratch
from sphpetsc.fit.compiled_kernels import fit_nodes, row_sum
from sphpetsc.fit.constants import LEBESGUE_ROUNDS, LIMIT, RANK
from sphpetsc.fit.widening import (
    FINE,
    NOT_DETERMINED,
    UNCOVERED,
    UNSTABLE,
    refit_needed,
    wider,
)
from sphpetsc.neighbours.compiled import k_nearest
from sphpetsc.neighbours.jit import kernel

__all__ = ["particle_rows_kernel", "rows_kernel"]

_wider = numba.njit(inline="always")(wider)  # the widening's neighbour count
_refit_needed = numba.njit(inline="always")(refit_needed)  # and its rule


@numba.njit(inline="always")
def _write_row(ucol, usum, u, scale, drop, out_col, out_val, nnz):
    """A row's u unique columns ``ucol`` and sums ``usum`` sorted by column (insertion: u ~
    50) and written from entry ``nnz`` on, times ``scale``, the exact zeros of scaled rows
    dropped (``drop``), as in numpy. Returns (entries written in all, this row's)."""
    for a in range(1, u):
        ca, va = ucol[a], usum[a]
        b = a
        while b > 0 and ucol[b - 1] > ca:
            ucol[b] = ucol[b - 1]
            usum[b] = usum[b - 1]
            b -= 1
        ucol[b] = ca
        usum[b] = va
    cnt = 0
    for a in range(u):
        v = usum[a] * scale
        if v != 0.0 or not drop:
            out_col[nnz] = ucol[a]
            out_val[nnz] = v
            nnz += 1
            cnt += 1
    return nnz, cnt


@kernel(error_model="numpy")
def rows_kernel(rows, xr, qs, valid, w, diag, scale, drop, widen, is_bnd, gvals, degree, k,
                cells, beta, fallback, tab, lebesgue, slot, out_cnt, out_col, out_val, out_rhs,
                out_reach):
    """Rows of −Δ_h from one fit per valid node, merged in place (see
    :meth:`sphpetsc.fit.compiled.CompiledLeastSquares.assemble_chunk`). ``slot`` (n + 1,)
    is −1 on entry and on return. A node whose k nearest do not determine the fit is
    refitted to its ⌈1.5 k'⌉ nearest until they do, and one whose Lebesgue constant
    exceeds ``lebesgue`` up to :data:`~sphpetsc.fit.constants.LEBESGUE_ROUNDS` times
    (``widen``, the rule of :func:`sphpetsc.fit.widening.widened`). Returns (rows done,
    entries written): it stops before a row with a node no fit determines (or any such
    node without ``widen``); the caller's general path then raises."""
    parent, _, gidx = tab
    nm, n2 = gidx.shape[0], parent.shape[0]
    s = scratch(nm, n2, k, 2)
    nq = qs.shape[1]
    n = cells.points.shape[0]
    # the fits of one row's nodes, then of one widened node
    nidx, ncoef = np.empty((nq, k), dtype=np.int64), np.empty((nq, k))
    nreach, nbad, nerr = np.empty(nq), np.empty(nq, dtype=np.int8), np.empty(nq)
    ucol = np.empty(nq * k + 1, dtype=np.int64)
    usum = np.empty(nq * k + 1)
    nnz = 0
    for i in range(qs.shape[0]):
        u = 0
        bsum = 0.0
        rmax = 0.0
        fit_nodes(qs[i:i + 1], valid[i:i + 1], degree, k, cells, beta, fallback, tab,
                  lebesgue, s, nidx, ncoef, nreach, nbad, nerr)
        r = -1
        for j in range(nq):
            if not valid[i, j]:
                continue
            r += 1
            qx, qy = qs[i, j, 0], qs[i, j, 1]
            kk, idx, coef, at, dk, bad = k, nidx, ncoef, r, nreach[r], nbad[r]
            rounds = 0
            while widen and kk < n and _refit_needed(bad, rounds):  # the ⌈1.5 k'⌉ nearest
                kk = _wider(kk, n)
                rounds += 1
                idx, coef = np.empty((1, kk), dtype=np.int64), np.empty((1, kk))
                wreach, wbad = np.empty(1), np.empty(1, dtype=np.int8)
                fit_nodes(qs[i:i + 1, j:j + 1], valid[i:i + 1, j:j + 1], degree, kk, cells,
                          beta, fallback, tab, lebesgue, scratch(nm, n2, kk, 2), idx, coef,
                          wreach, wbad, np.empty(1))
                at, dk, bad = 0, wreach[0], wbad[0]
            if bad == 1:  # not determined even by all: the general path raises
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
                col = idx[at, m]
                v = coef[at, m] * wij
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
        nnz, out_cnt[i] = _write_row(ucol, usum, u, scale[i], drop, out_col, out_val, nnz)
        out_rhs[i] = bsum
        out_reach[i] = rmax
    return qs.shape[0], nnz


@kernel(error_model="numpy")
def particle_rows_kernel(rows, xr, qs, valid, w, diag, scale, drop, widen, is_bnd, gvals, k,
                         cells, beta, fallback, tab, lebesgue, out_cnt, out_col, out_val,
                         out_rhs, out_reach):
    """Rows of −Δ_h from one fit per row (the rule ``lsqp``, 2D; see
    :meth:`sphpetsc.fit.compiled.CompiledPerParticle.assemble_chunk`): the centre's k
    nearest (:func:`~sphpetsc.neighbours.compiled.k_nearest`), its fit and the row's
    functional Σ_j w_ij c(x_ij) (:func:`~sphpetsc.fit.compiled_kernels.row_sum`), negated
    into the row's sorted columns with the diagonal Σ_j w_ij; boundary columns go to the
    right-hand side. A centre is refitted to its ⌈1.5 k'⌉ nearest while its fit is not
    determined or its disk misses a node, and while its Lebesgue constant exceeds
    ``lebesgue`` for the first :data:`~sphpetsc.fit.constants.LEBESGUE_ROUNDS` refits (the
    rule of :func:`sphpetsc.fit.per_particle.per_particle_widened`; ``widen`` off: no
    refit). Returns (rows done, entries written, failed): it stops before a row that no
    fit determines (``failed``, for the caller's general path to report) or whose entries
    do not fit in ``out_col``."""
    parent, _, gidx = tab
    nm, n2 = gidx.shape[0], parent.shape[0]
    nq = qs.shape[1]
    n = cells.points.shape[0]
    bound = min(lebesgue, LIMIT)
    s = scratch(nm, n2, k, 2)
    e = np.empty((nq, 2))
    ys, ev, wv, ysum = np.empty((nm, nq)), np.empty((2, nq)), np.empty(nq), np.empty(nm)
    ucol = np.empty(k + 1, dtype=np.int64)
    usum = np.empty(k + 1)
    nnz = 0
    for i in range(qs.shape[0]):
        cx, cy = xr[i, 0], xr[i, 1]
        rmax = 0.0
        nv = 0
        for j in range(nq):
            if valid[i, j]:
                rmax = max(rmax, np.sqrt((qs[i, j, 0] - cx) ** 2 + (qs[i, j, 1] - cy) ** 2))
                nv += 1
        u = 0
        bsum = 0.0
        reach = 0.0
        if nv > 0:
            kk, rounds, sk = k, 0, s
            while True:
                dk = k_nearest(cells, cx, cy, kk, beta, fallback, sk.bd2, sk.slots, sk.idx,
                               sk.z)
                if dk < rmax:  # the fit's disk misses a node
                    code = UNCOVERED
                else:
                    for j in range(nq):
                        e[j, 0] = (qs[i, j, 0] - cx) / dk
                        e[j, 1] = (qs[i, j, 1] - cy) / dk
                    leb, worst = row_sum(sk.z, kk, e, valid[i], w[i], tab, np.sqrt(kk),
                                         bound, sk, ys, ev, wv, ysum)
                    code = (NOT_DETERMINED if not (worst > RANK and leb <= LIMIT)
                            else UNSTABLE if leb > lebesgue else FINE)
                if code == FINE:
                    break
                if code == UNSTABLE and (rounds >= LEBESGUE_ROUNDS or kk == n or not widen):
                    break  # well determined, only not as stable as wished: kept
                if kk == n or not widen:
                    return i, nnz, True
                kk = _wider(kk, n)
                rounds += 1
                sk = scratch(nm, n2, kk, 2)
                if kk + 1 > len(ucol):
                    ucol, usum = np.empty(kk + 1, dtype=np.int64), np.empty(kk + 1)
            reach = dk + 2.0 * rmax  # as the general path: d_k + |x_ij − x_i| + |x_ij − x_i|
            for m in range(kk):  # −Σ_j w_ij c_m(x_ij), boundary columns to the rhs
                col = sk.idx[m]
                v = -sk.c[m]
                if is_bnd[col]:
                    bsum += v * gvals[col]
                else:
                    ucol[u] = col
                    usum[u] = v
                    u += 1
        col = rows[i]  # the diagonal, after the fit's entry of its own particle
        a = 0
        while a < u and ucol[a] != col:
            a += 1
        if a < u:
            usum[a] += diag[i]
        else:
            ucol[u] = col
            usum[u] = diag[i]
            u += 1
        if nnz + u > out_col.shape[0]:  # out of room: the rest to the caller
            return i, nnz, False
        nnz, out_cnt[i] = _write_row(ucol, usum, u, scale[i], drop, out_col, out_val, nnz)
        out_rhs[i] = bsum
        out_reach[i] = reach
    return qs.shape[0], nnz, False
