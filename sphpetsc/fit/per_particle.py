"""The rules ``lsqp`` and ``lsqpa``: one least-squares fit per particle, and its refits.

One polynomial is fitted around each *centre* (the particle whose quadrature nodes the
queries are) and evaluated at all its nodes: one fit per particle instead of one per node.
A centre is refitted to more neighbours while its fit is not determined, does not cover
its queries, or has a Lebesgue constant above the scheme's bound
(:func:`per_particle_widened`); ``lsqpa`` anchors the fit at the particle
(:func:`per_particle`). The numpy rule (:class:`PerParticleLeastSquares`) and the compiled
one (:class:`sphpetsc.fit.compiled.CompiledPerParticle`) share both.
"""

from __future__ import annotations

import numpy as np

from sphpetsc.fit import monomials
from sphpetsc.fit.constants import LEBESGUE_ROUNDS, LIMIT, RANK
from sphpetsc.fit.least_squares import forward_substitution
from sphpetsc.fit.per_node import LeastSquaresInterpolator
from sphpetsc.fit.protocol import Interpolation, grouped_queries
from sphpetsc.fit.widening import not_determined, pad, widen_rows, wider

__all__ = ["PerParticleLeastSquares", "per_particle", "per_particle_widened"]

_CHUNK = 2048  # centres per vectorised batch of the QR fits
_ROW_CHUNK = 512  # centres per batch of the row sums: (s, P, M) temporaries, ~25 MB in 3D


def _backward(r: np.ndarray, y: np.ndarray) -> np.ndarray:
    """x = R⁻¹ y for upper triangular R (s, M, M) and y (s, M, P), by back substitution
    vectorised over the centres."""
    m = r.shape[1]
    x = np.empty_like(y)
    with np.errstate(invalid="ignore", divide="ignore"):
        for j in range(m - 1, -1, -1):
            acc = y[:, j, :]
            if j < m - 1:
                acc = acc - np.einsum("sl,slp->sp", r[:, j, j + 1:], x[:, j + 1:, :])
            x[:, j, :] = acc / r[:, j, j, None]
    return x


def per_particle_widened(fit, centres, q, valid, k, n, widen, name, degree) -> Interpolation:
    """One fit per centre (``fit(k, centres, q, valid)`` → indices, coefficients, reach,
    bad per centre: 0 fine, 1 not determined, 2 not covering its queries, 3 a Lebesgue
    constant above the bound), each bad centre refitted to its ⌈1.5 k'⌉ nearest until it
    is fine (``widen``; else ``ValueError``); a fit bad only by its Lebesgue constant is
    kept after :data:`LEBESGUE_ROUNDS` refits or when no wider fit is possible."""
    idx, coef, reach, bad = fit(k, centres, q, valid)
    counts = valid.sum(axis=1)
    first = np.concatenate([[0], np.cumsum(counts)])
    rounds = 0
    while bad.any():
        if rounds >= LEBESGUE_ROUNDS or k == n or not widen:
            bad[bad == 3] = 0  # well determined, only not as stable as wished: kept
            if not bad.any():
                break
        rounds += 1
        which = np.flatnonzero(bad)
        if not widen or k == n:
            b = centres[which[0]]
            if bad[which[0]] == 1:
                raise not_determined(name, k, degree, b)
            raise ValueError(f"{name} interpolation: the {k} particles nearest to "
                             f"({b[0]:.6g}, {b[1]:.6g}) do not reach its farthest quadrature "
                             "point; use more neighbours")
        k = wider(k, n)
        w_idx, w_coef, w_reach, w_bad = fit(k, centres[which], q[which], valid[which])
        ok = (w_bad == 0) | (w_bad == 3)  # a wider fit replaces a poorly conditioned one
        rows = (np.concatenate([np.arange(first[c], first[c + 1]) for c in which[ok]])
                if ok.any() else np.empty(0, dtype=np.int64))
        sub = np.repeat(ok, counts[which])
        idx, coef, reach = widen_rows(idx, coef, reach, rows, w_idx[sub], w_coef[sub],
                                      w_reach[sub])
        bad = np.zeros_like(bad)
        bad[which] = w_bad
    return Interpolation(idx, coef, reach)


def per_particle(fit, points, centres, q, valid, k, widen, name, degree,
                  anchor: bool) -> Interpolation:
    """The rules ``lsqp``/``lsqpa`` (:class:`PerParticleLeastSquares`) from a per-centre
    ``fit`` (see :func:`per_particle_widened`): the fit P_i evaluated at every query;
    with ``anchor``, where the centre is a particle m, the value at q is taken as
    u_m + P_i(q) − P_i(x_i) (exact for the same polynomials)."""
    if not anchor:
        return per_particle_widened(fit, centres, q, valid, k, len(points), widen, name,
                                     degree)
    active = valid.any(axis=1)
    q2 = np.concatenate([q, centres[:, None, :]], axis=1)
    v2 = np.concatenate([valid, active[:, None]], axis=1)
    res = per_particle_widened(fit, centres, q2, v2, k, len(points), widen, name, degree)
    counts = v2.sum(axis=1)
    last = np.cumsum(counts) - 1  # each centre's own row (its query list ends with it)
    grp = np.repeat(np.arange(len(centres)), counts)
    own = last[grp]
    me = res.indices[own, 0]  # the nearest: the centre's own particle, if it is one
    hit = np.all(points[me] == centres[grp], axis=1)
    coef = res.coefficients - np.where(hit[:, None], res.coefficients[own], 0.0)
    keep = np.ones(len(grp), dtype=bool)
    keep[last[active]] = False
    return Interpolation(np.column_stack([res.indices, me])[keep],
                         np.column_stack([coef, hit.astype(float)])[keep], res.reach[keep])


class PerParticleLeastSquares(LeastSquaresInterpolator):
    """The rule ``lsqp``: one least-squares fit per particle, evaluated at all its nodes.

    With :meth:`around`, the polynomial P_i of total degree ``degree`` is fitted once
    around each *centre* x_i to its k nearest particles (ties by id), by Householder QR of
    the Vandermonde V on z = (p − x_i)/d_k (V = QR); the coefficients of its value at a
    query q are c(q) = V (VᵀV)⁻¹ φ(z_q) = Q R⁻ᵀ φ(z_q) (rule ``lsqp``). With ``anchor``
    (rule ``lsqpa``), where the centre is a particle m (the stencil's case), the value at
    q is u_m + P_i(q) − P_i(x_i), coefficients c(q) − c(x_i) + e_m, so that the stencil's
    row Σ_j w_j (u(x_ij) − u_i) is Σ_j w_j (P_i(x_ij) − P_i(x_i)) = ΔP_i(x_i) for a rule
    exact for w·P_i, whatever the kernel (a GMLS Laplacian); ``lsqp``'s row is that plus
    (P_i(x_i) − u_i) Σ_j w_j (docs/method/kernels.md). Both are exact for the polynomials
    of the degree, as ``lsq`` is. This costs one fit per particle instead of one per
    quadrature node; the per-node rule ``lsq`` is the paper's reading. The reach of a
    query is d_k + |q − x_i|: the answer depends on the particles within d_k of x_i,
    which lie within that radius of q.

    A centre is refitted to its ⌈1.5 k'⌉ nearest (``widen``, default on) while V is rank
    deficient (min_j |R_jj|/‖V_j‖ ≤ 1e-10), Σ|c| > 1e6 at a query, or d_k is below the
    distance of its farthest query (the fit's disk must cover every node). Called on
    query points alone (``__call__``), each query is its own centre (the ``lsq`` fit,
    by QR).
    """

    name = "lsqp"
    #: every node of a row gets the same neighbour list (the stencil merges them)
    shared_rows = True

    def __init__(self, points: np.ndarray, ids: np.ndarray, degree: int = 3, k: int = 20,
                 workers: int = 1, widen: bool | None = True, anchor: bool = False,
                 lebesgue: float = np.inf):
        super().__init__(points, ids, degree, k, workers, fit="qr",
                         widen=True if widen is None else widen)
        self.lebesgue = float(lebesgue)
        self.anchor = bool(anchor)
        self.name = "lsqpa" if anchor else "lsqp"

    def around(self, centres: np.ndarray, q: np.ndarray, valid: np.ndarray | None = None
               ) -> Interpolation:
        """The interpolation of ``q[valid]`` (row-major), one fit per row of ``centres``."""
        centres, q, valid = grouped_queries(centres, q, valid)
        return per_particle(self._fit_centres, self.points, centres, q, valid, self.k,
                             self.widen, self.name, self.degree, self.anchor)

    def row_sums(self, centres: np.ndarray, q: np.ndarray, valid: np.ndarray,
                 w: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Σ_j w_j c(q_j) over each centre's valid queries: the quadrature sum of a row,
        one functional of the fit, so one triangular solve instead of one per node.

        The same fits, refits and reach as :meth:`around` (``anchor`` off): a centre's
        Lebesgue constant at its queries is certified by Σ|c(q)| ≤ √k ‖R⁻ᵀφ(q)‖ and
        computed node by node only where that bound exceeds the scheme's.

        Returns
        -------
        (indices (M, K), sums (M, K), reach of each valid query (row-major))
        """
        centres, q, valid = grouped_queries(centres, q, valid)
        w = np.where(valid, w, 0.0)
        k, n = self.k, len(self.points)
        idx, val, reach, bad = self._row_sums(k, centres, q, valid, w)
        counts = valid.sum(axis=1)
        first = np.concatenate([[0], np.cumsum(counts)])
        rounds = 0
        while bad.any():  # the refits of per_particle_widened, centre by centre
            if rounds >= LEBESGUE_ROUNDS or k == n or not self.widen:
                bad[bad == 3] = 0
                if not bad.any():
                    break
            rounds += 1
            which = np.flatnonzero(bad)
            if not self.widen or k == n:
                b = centres[which[0]]
                if bad[which[0]] == 1:
                    raise not_determined(self.name, k, self.degree, b)
                raise ValueError(f"{self.name} interpolation: the {k} particles nearest "
                                 f"to {tuple(float(f'{x:.6g}') for x in b)} do not reach "
                                 "its farthest quadrature point; use more neighbours")
            k = wider(k, n)
            w_idx, w_val, w_reach, w_bad = self._row_sums(k, centres[which], q[which],
                                                          valid[which], w[which])
            ok = (w_bad == 0) | (w_bad == 3)
            idx, val = pad(idx, val, k)
            idx[which[ok]], val[which[ok]] = w_idx[ok], w_val[ok]
            if ok.any():
                rows = np.concatenate([np.arange(first[c], first[c + 1]) for c in which[ok]])
                reach[rows] = w_reach[np.repeat(ok, counts[which])]
            bad = np.zeros_like(bad)
            bad[which] = w_bad
        return idx, val, reach

    def _row_sums(self, k: int, centres: np.ndarray, q: np.ndarray, valid: np.ndarray,
                  w: np.ndarray):
        """One QR fit per centre to its k nearest and its row sum (see :meth:`row_sums`):
        indices (M, k), sums (M, k), reach per valid query, bad per centre (the codes of
        :func:`per_particle_widened`)."""
        m = len(centres)
        counts = valid.sum(axis=1)
        first = np.concatenate([[0], np.cumsum(counts)])
        out_idx = np.zeros((m, k), dtype=np.int64)
        out_val = np.zeros((m, k))
        out_reach = np.empty(int(first[-1]))
        bad = np.zeros(m, dtype=np.int8)
        for sel, c, idx, dk, z in self._batches(k, centres, counts, _ROW_CHUNK):
            off = q[sel] - c[:, None, :]
            dist = np.sqrt(np.einsum("...i,...i->...", off, off))
            v = valid[sel]
            rmax = np.where(v, dist, 0.0).max(axis=1)
            val, leb, sing = self._fit_sums(k, z, off / dk[:, None, None], v, w[sel])
            big = ~(leb <= LIMIT)
            out_idx[sel] = idx
            out_val[sel] = np.where((sing | big)[:, None], 0.0, val)
            rows = np.concatenate([np.arange(first[i], first[i + 1]) for i in sel])
            out_reach[rows] = (dk[:, None] + dist)[v]
            bad[sel] = np.where(sing | big, 1, np.where(dk < rmax, 2,
                                                        np.where(leb > self.lebesgue, 3, 0)))
        return out_idx, out_val, out_reach, bad

    def _fit_sums(self, k: int, z: np.ndarray, e: np.ndarray, v: np.ndarray, w: np.ndarray):
        """The fits of a batch of centres and their row sums: z (s, k, d) the neighbours'
        scaled offsets, e (s, P, d) the nodes', ``v`` the valid nodes, ``w`` their
        weights (0 where not valid). Returns (sums (s, k), Lebesgue constants (s,): 0 where
        certified ≤ the bound, rank deficient (s,)). The numpy path; the compiled one is
        :class:`sphpetsc.fit.compiled.CompiledRowSums`."""
        vand = monomials.values(z, self.degree)
        bound = min(self.lebesgue, LIMIT) / np.sqrt(k)  # ‖c‖₁ ≤ √k ‖c‖₂ = √k ‖y‖₂
        rr = np.linalg.qr(vand, mode="r")  # Q = V R⁻¹ is never formed
        with np.errstate(invalid="ignore", divide="ignore"):
            worst = (np.abs(np.diagonal(rr, axis1=1, axis2=2))
                     / np.linalg.norm(vand, axis=1)).min(axis=1)
        sing = ~(worst > RANK)
        rr[sing] = np.eye(rr.shape[1])  # placeholder: these centres are refitted
        phi = monomials.values(e, self.degree)  # (s, P, nm)
        phi[~v] = 0.0
        y = forward_substitution(rr, phi)
        del phi
        with np.errstate(invalid="ignore"):
            unsure = ~(np.sqrt(np.einsum("sap,sap->sp", y, y)).max(axis=1) <= bound)
        leb = np.zeros(len(z))  # certified ≤ the bound: only compared with it
        if unsure.any():  # the Lebesgue constant node by node (NaN stays NaN)
            cu = vand[unsure] @ _backward(rr[unsure], y[unsure])  # (u, k, P)
            leb[unsure] = np.where(v[unsure], np.abs(cu).sum(axis=1), 0.0).max(axis=1)
        ysum = np.einsum("sap,sp->sa", y, w)
        val = np.einsum("ska,sa->sk", vand, _backward(rr, ysum[:, :, None])[:, :, 0])
        return val, leb, sing

    def _batches(self, k: int, centres: np.ndarray, counts: np.ndarray, chunk: int):
        """Per batch of ``chunk`` centres, those with queries: (their positions, centres,
        k nearest, d_k, the neighbours' offsets z = (p − x_i)/d_k (s, k, d))."""
        for lo in range(0, len(centres), chunk):
            sel = lo + np.flatnonzero(counts[lo:lo + chunk])
            if not len(sel):
                continue
            c = centres[sel]
            idx, d2k = self.search.exact(c, k)
            dk = np.sqrt(d2k)
            yield sel, c, idx, dk, (self.points[idx] - c[:, None, :]) / dk[:, None, None]

    def _fit_centres(self, k: int, centres: np.ndarray, q: np.ndarray, valid: np.ndarray):
        """One QR fit per centre to its k nearest (see the class docstring)."""
        nq = int(valid.sum())
        out_idx = np.empty((nq, k), dtype=np.int64)
        out_coef = np.zeros((nq, k))
        out_reach = np.empty(nq)
        bad = np.zeros(len(centres), dtype=np.int8)
        counts = valid.sum(axis=1)
        first = np.concatenate([[0], np.cumsum(counts)])
        for sel, c, idx, dk, z in self._batches(k, centres, counts, _CHUNK):
            vand = monomials.values(z, self.degree)
            qq, rr = np.linalg.qr(vand)
            diag = np.abs(np.diagonal(rr, axis1=1, axis2=2))
            with np.errstate(invalid="ignore", divide="ignore"):
                worst = (diag / np.linalg.norm(vand, axis=1)).min(axis=1)
            off = q[sel] - c[:, None, :]
            dist = (np.hypot(off[..., 0], off[..., 1]) if off.shape[-1] == 2
                    else np.sqrt(np.einsum("...i,...i->...", off, off)))
            v = valid[sel]
            rmax = np.where(v, dist, 0.0).max(axis=1)
            sing = ~(worst > RANK)
            rr[sing] = np.eye(rr.shape[1])  # placeholder: these centres are refitted
            e = off / dk[:, None, None]
            phi = monomials.values(e, self.degree)  # (m, P, nm)
            w = np.linalg.solve(np.transpose(rr, (0, 2, 1)), np.transpose(phi, (0, 2, 1)))
            coef = np.transpose(qq @ w, (0, 2, 1))  # (m, P, k)
            rows = np.concatenate([np.arange(first[i], first[i + 1]) for i in sel])
            out_idx[rows] = np.repeat(idx, counts[sel], axis=0)
            out_reach[rows] = (dk[:, None] + dist)[v]
            cv = coef[v]
            # the fit's Lebesgue constant at its queries (NaN stays NaN: not determined)
            leb = np.zeros(len(sel))
            np.maximum.at(leb, np.repeat(np.arange(len(sel)), counts[sel]),
                          np.abs(cv).sum(axis=1))
            big = ~(leb <= LIMIT)
            cv[np.repeat(sing | big, counts[sel])] = 0.0
            out_coef[rows] = cv
            bad[sel] = np.where(sing | big, 1, np.where(dk < rmax, 2,
                                                        np.where(leb > self.lebesgue, 3, 0)))
        return out_idx, out_coef, out_reach, bad

