"""The compiled (numba) least-squares queries: the k nearest, their fit, its check.

A query's work is written once, in :func:`fit_nodes`: the k nearest and their scaled
offsets z = (p − q)/d_k (:func:`sphpetsc.neighbours.compiled.k_nearest`), the fit of
:mod:`sphpetsc.fit.compiled_fits` by the degree's recipe and its checks, for a batch of
queries, straight into the output rows. The per-node kernel (:func:`lsq_kernel`), the
whole-row kernel (:mod:`sphpetsc.fit.compiled_rows`, a row at a time) and the widening
refits (one query) all run it; the per-particle kernel (:func:`particle_kernel`) searches
once per centre and fits once.

Why no ``inline="always"`` helper, no NamedTuple field read in the query loop and no
function between the loop and the search: numba counts references to the arrays a
function hands on to another, on every call, and an inlined helper's or a tuple's arrays
likewise; once per query that cost 4 to 10 % of the per-node kernel at degree 3
(docs/results/compiled_kernel/compiled_kernel.md). All on one thread. The search is 2D;
the fits take z (d, k) in any dimension: :func:`sums_kernel`, the per-particle rows of 3D
(their neighbours found by the numpy path's KD-tree), runs the same QR.
"""

from __future__ import annotations

import numpy as np

from sphpetsc.fit.compiled_fits import (
    FIT_MATH,
    apply_q,
    exactness_error,
    fit_normal,
    fit_qr,
    qr_evaluate,
    qr_factor,
    r_transposed_solve_many,
    scratch,
)
from sphpetsc.fit.constants import EXACTNESS, LIMIT, QR_FROM, RANK
from sphpetsc.neighbours.compiled import k_nearest
from sphpetsc.neighbours.jit import kernel

__all__ = ["fit_nodes", "lsq_kernel", "particle_kernel", "row_sum", "sums_kernel"]


@kernel(error_model="numpy")
def fit_nodes(qs, valid, degree, k, cells, beta, fallback, tab, lebesgue, s, out_idx,
              out_coef, out_reach, out_bad, out_err):
    """The k nearest and the fit of every valid query of ``qs`` (M, P, 2), into rows 0, 1,
    … of the outputs (the valid queries, row-major): indices, coefficients, reach d_k,
    ``bad`` (int8, the codes of :mod:`sphpetsc.fit.widening`): 1 where a coefficient is
    not finite, Σ|c| exceeds the limit, the fit does not reproduce its monomials or (QR) V
    is rank deficient, else 3 where Σ|c| exceeds ``lebesgue``, else 0; and the exactness
    error. ``s`` is a :class:`~sphpetsc.fit.compiled_fits.Scratch` for k neighbours."""
    parent, var, gidx = tab
    nm = gidx.shape[0]
    bd2, slots, idx, z, c, mon, mom, chol, y, vt, tau, cnorm, rdiag = s[:13]
    row = 0
    for i in range(qs.shape[0]):
        for j in range(qs.shape[1]):
            if not valid[i, j]:
                continue
            dk = k_nearest(cells, qs[i, j, 0], qs[i, j, 1], k, beta, fallback, bd2, slots,
                           idx, z)
            rank = np.inf
            if degree < QR_FROM:
                fit_normal(z, k, parent, var, gidx, mon, mom, chol, y, c)
            else:
                rank = fit_qr(z, k, nm, parent, var, vt, tau, cnorm, rdiag, c, mon)
            exact = exactness_error(k, nm, mon, c)
            total = 0.0
            for m in range(k):
                out_idx[row, m] = idx[m]
                out_coef[row, m] = c[m]
                total += abs(c[m])
            out_reach[row] = dk
            out_bad[row] = (0 if total <= lebesgue else 3) if (
                total <= LIMIT and exact <= EXACTNESS and rank > RANK) else 1
            out_err[row] = exact  # NaN too: not below the limits
            row += 1


@kernel(error_model="numpy")
def lsq_kernel(qs, valid, degree, k, cells, beta, fallback, tab, lebesgue, out_idx,
               out_coef, out_reach, out_bad, out_err):
    """:func:`fit_nodes` of all queries, with its scratch."""
    parent, _, gidx = tab
    fit_nodes(qs, valid, degree, k, cells, beta, fallback, tab, lebesgue,
              scratch(gidx.shape[0], parent.shape[0], k, 2), out_idx, out_coef, out_reach,
              out_bad, out_err)


@kernel(error_model="numpy")
def particle_kernel(centres, qs, valid, k, cells, beta, fallback, tab, lebesgue, out_idx,
                    out_coef, out_reach, out_bad):
    """One QR fit per centre (its k nearest), evaluated at each of its valid queries.

    Row r of the outputs is the r-th valid query (row-major). ``out_bad[i]`` (per centre):
    1 = V rank deficient or a coefficient sum above the limit, 2 = the fit's disk
    (radius d_k) does not cover the centre's queries, 3 = a coefficient sum (the Lebesgue
    constant) above ``lebesgue`` (coefficients still written); 0 = fine."""
    parent, var, gidx = tab
    nm = gidx.shape[0]
    bd2, slots, idx, z, c, _, _, _, _, vt, tau, cnorm, rdiag, phi, e, w = scratch(
        nm, parent.shape[0], k, 2)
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
        dk = k_nearest(cells, cx, cy, k, beta, fallback, bd2, slots, idx, z)
        worst = qr_factor(z, k, nm, parent, var, vt, tau, rdiag, cnorm)
        if not worst > RANK:  # NaN too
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
                out_idx[r, m] = idx[m]
            out_reach[r] = dk + np.sqrt(ox * ox + oy * oy)
            if out_bad[i] == 0 or out_bad[i] == 3:
                e[0, 0] = ox / dk
                e[1, 0] = oy / dk
                qr_evaluate(e, k, nm, parent, var, vt, tau, rdiag, phi, w, c)
                total = 0.0
                for m in range(k):
                    out_coef[r, m] = c[m]
                    total += abs(c[m])
                if not total <= LIMIT:
                    out_bad[i] = 1
                elif total > lebesgue:
                    out_bad[i] = 3
            r += 1


@kernel(fastmath=FIT_MATH, error_model="numpy")
def row_sum(z, k, e, valid, w, tab, root, bound, s, ys, ev, wv, ysum):
    """One QR fit to k neighbours at the scaled offsets ``z`` (d, k) and its row sum over
    the valid nodes: the row's one linear functional Σ_j w_j c(e_j) = Q [Σ_j w_j R⁻ᵀ φ(e_j);
    0] into ``s.c`` (k,), one application of Q instead of one per node.

    ``e`` (P, d) are the nodes' scaled offsets, ``valid`` (P,) the nodes wanted, ``w`` (P,)
    their weights; ``s`` a :class:`~sphpetsc.fit.compiled_fits.Scratch` for k neighbours
    in d variables; work arrays ``ys`` (nm, P), ``ev`` (d, P), ``wv`` (P,), ``ysum`` (nm,).
    Returns (Lebesgue constant max_j Σ_m |c_m(e_j)|, the rank measure min_j |R_jj|/‖V_j‖).
    The Lebesgue constant is computed node by node only where the bound
    √k ‖R⁻ᵀ φ(e_j)‖ ≥ Σ|c(e_j)| (``root`` = √k) exceeds ``bound``; else it is returned as
    0 (certified below it). NaN stays NaN; where V is rank deficient (rank ≤ RANK)
    nothing else is computed."""
    parent, var, gidx = tab
    nm = gidx.shape[0]
    d = z.shape[0]
    c, vt, tau, cnorm, rdiag = s.c, s.vt, s.tau, s.cnorm, s.rdiag
    worst = qr_factor(z, k, nm, parent, var, vt, tau, rdiag, cnorm)
    if not worst > RANK:  # NaN too
        return 0.0, worst
    nv = 0
    for j in range(e.shape[0]):  # the valid nodes, side by side
        if valid[j]:
            for a in range(d):
                ev[a, nv] = e[j, a]
            wv[nv] = w[j]
            nv += 1
    r_transposed_solve_many(ev, nv, nm, parent, var, vt, rdiag, ys)  # R⁻ᵀ φ per node
    unsure = False
    for j in range(nv):
        t = 0.0
        for a in range(nm):
            t += ys[a, j] * ys[a, j]
        unsure = unsure or not root * np.sqrt(t) <= bound
    for a in range(nm):
        ya = ys[a]
        t = 0.0
        for j in range(nv):
            t += wv[j] * ya[j]
        ysum[a] = t
    leb = 0.0
    if unsure:  # the Lebesgue constant node by node: c = Q [y; 0]
        for r in range(nv):
            for a in range(nm):
                c[a] = ys[a, r]
            for a in range(nm, k):
                c[a] = 0.0
            apply_q(vt, tau, nm, c)
            t = 0.0
            for m in range(k):
                t += abs(c[m])
            if leb == leb and not t <= leb:  # NaN sticks
                leb = t
    for a in range(nm):
        c[a] = ysum[a]
    for a in range(nm, k):
        c[a] = 0.0
    apply_q(vt, tau, nm, c)
    return leb, worst


@kernel(fastmath=FIT_MATH, error_model="numpy")
def sums_kernel(z, e, valid, w, tab, bound, out_val, out_leb, out_sing):
    """:func:`row_sum` of every centre, in any dimension d: the compiled
    :meth:`~sphpetsc.fit.per_particle.PerParticleLeastSquares.row_sums`.

    Centre i fits its k neighbours at the scaled offsets ``z[i]`` (d, k); its row
    Σ_j w[i, j] c(e[i, j]) over the valid nodes (``e`` (M, P, d) the scaled node offsets)
    goes to ``out_val[i]`` (k,), its Lebesgue constant (0 where certified ≤ ``bound``) to
    ``out_leb[i]``; ``out_sing[i]``: V rank deficient (the row is then meaningless)."""
    parent, _, gidx = tab
    nm = gidx.shape[0]
    d, k = z.shape[1], z.shape[2]
    s = scratch(nm, parent.shape[0], k, d)
    ys, ev = np.empty((nm, e.shape[1])), np.empty((d, e.shape[1]))
    wv, ysum = np.empty(e.shape[1]), np.empty(nm)
    root = np.sqrt(k)
    for i in range(z.shape[0]):
        leb, worst = row_sum(z[i], k, e[i], valid[i], w[i], tab, root, bound, s, ys, ev, wv,
                             ysum)
        out_leb[i] = leb
        out_sing[i] = not worst > RANK
        if out_sing[i]:
            continue
        for m in range(k):
            out_val[i, m] = s.c[m]
