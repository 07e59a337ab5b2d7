"""The rule ``lsq`` on the numpy path: one least-squares fit per quadrature node.

A polynomial of total degree ``degree`` (1 to 7) is fitted to the k nearest particles of
each query (ties by global id), on monomials centred at the query and scaled by the k-th
distance, and evaluated there (:mod:`sphpetsc.fit.node_fits`). The search is the numpy
path's grouped search (:class:`~sphpetsc.neighbours.candidates.CandidateSearch`); a fit
its k nearest do not determine, or whose Lebesgue constant Σ|c| exceeds the scheme's bound
(``lebesgue``), is widened (:mod:`sphpetsc.fit.widening`). This path is
the reference that the compiled kernel (:mod:`sphpetsc.fit.compiled`) is tested against.
"""

from __future__ import annotations

import numpy as np

from sphpetsc.fit.constants import QR_FROM
from sphpetsc.fit.node_fits import NodeFits
from sphpetsc.fit.protocol import Interpolation, Interpolator, check_fit_arguments, grouped_queries
from sphpetsc.fit.widening import lebesgue_codes, not_determined, widen_rows, widened
from sphpetsc.neighbours.candidates import CandidateSearch

__all__ = ["DEGREES", "LeastSquaresInterpolator"]

#: Polynomial degrees the least-squares rules accept.
DEGREES = (1, 2, 3, 4, 5, 6, 7)
_CENTRES = 256  # centres per vectorised batch of the search (bounds temporary memory)
_FIT_CHUNK = 2048  # queries per vectorised batch of the fit


class LeastSquaresInterpolator(Interpolator):
    """Least-squares polynomial of total degree ``degree`` through the ``k`` nearest
    particles, evaluated at the query point (module docstring).

    ``reach`` is d_k: every particle within d_k of q (ties included) decides the answer,
    and nothing else does. ``fit`` is the recipe (:data:`~sphpetsc.fit.node_fits.FITS`;
    default Cholesky below degree 5, QR from it). Widening (``widen``; default from degree
    5 on) refits a query whose k nearest do not determine the polynomial to its ⌈1.5 k'⌉
    nearest until they do; without it such a query is a ``ValueError``. With widening, a
    fit whose Lebesgue constant Σ_m |c_m| exceeds ``lebesgue`` (default: no bound) is
    refitted likewise, at most :data:`~sphpetsc.fit.constants.LEBESGUE_ROUNDS` times
    (:func:`~sphpetsc.fit.widening.refit_needed`).
    """

    name = "lsq"

    def __init__(self, points: np.ndarray, ids: np.ndarray, degree: int = 3, k: int = 20,
                 workers: int = 1, fit: str | None = None, widen: bool | None = None,
                 lebesgue: float = np.inf):
        check_fit_arguments("lsq", degree, k, len(points), DEGREES)
        self.fits = NodeFits(degree, ("qr" if degree >= QR_FROM else "cholesky")
                             if fit is None else fit)
        self.fit = self.fits.fit
        self.widen = degree >= QR_FROM if widen is None else bool(widen)
        self.degree, self.k, self.workers = int(degree), int(k), workers
        self.lebesgue = float(lebesgue)
        self.search = CandidateSearch(points, ids, self.k, workers)
        self.points, self.ids = self.search.points, self.search.ids

    @property
    def search_seconds(self) -> float:
        """Seconds spent searching: the cell index, the candidates and the KD-tree."""
        return self.search.seconds

    def __call__(self, q: np.ndarray) -> Interpolation:
        q = np.asarray(q, dtype=float).reshape(-1, 2)
        return self.around(q, q[:, None, :])

    def around(self, centres: np.ndarray, q: np.ndarray, valid: np.ndarray | None = None
               ) -> Interpolation:
        """The interpolation at query points grouped around centres.

        ``q`` (M, P, 2) holds P query points near each of the M ``centres`` (M, 2) (the
        grouping only speeds the search: all queries of a centre share one candidate
        disk); ``valid`` (M, P) selects the queries wanted (all if omitted). Returns the
        interpolation of ``q[valid]``, in that (row-major) order.
        """
        centres, q, valid = grouped_queries(centres, q, valid)
        counts = valid.sum(axis=1)
        nq = int(counts.sum())
        indices = np.empty((nq, self.k), dtype=np.int64)
        coefs = np.empty((nq, self.k))
        reach = np.empty(nq)
        offsets = np.concatenate([[0], np.cumsum(counts)])
        bad = []
        for lo in range(0, len(centres), _CENTRES):
            hi = min(len(centres), lo + _CENTRES)
            a, b = offsets[lo], offsets[hi]
            if a < b:
                bad.append(a + self._batch(centres[lo:hi], q[lo:hi], valid[lo:hi],
                                           indices[a:b], coefs[a:b], reach[a:b]))
        bad = np.concatenate(bad) if bad else np.empty(0, dtype=np.int64)
        if len(bad):
            wide = widened(self._refit, q[valid][bad], self.k, len(self.points), self.name,
                           self.degree)
            indices, coefs, reach = widen_rows(indices, coefs, reach, bad, *wide)
        return Interpolation(indices, coefs, reach)

    def _refit(self, k: int, q: np.ndarray):
        """The k nearest of each query (KD-tree) and their QR fit: a widening round."""
        idx, d2 = self.search.exact(q, k)
        dk = np.sqrt(d2)
        zx = (self.points[idx, 0] - q[:, 0, None]) / dk[:, None]
        zy = (self.points[idx, 1] - q[:, 1, None]) / dk[:, None]
        coef = np.empty_like(zx)
        return idx, coef, dk, lebesgue_codes(self.fits.qr(zx, zy, coef), coef, self.lebesgue)

    def _batch(self, c, q, valid, out_idx, out_coef, out_reach) -> np.ndarray:
        """Neighbours and fits of one batch of centres, written into the out arrays.

        Returns the positions (in the batch's valid queries) of the fits to refit: not
        determined or above the Lebesgue bound (only with widening; without it the first
        raises, and the bound is not applied)."""
        rows, idx, px, py, dk = self.search.grouped(c, q, valid, self.k)
        out_idx[:] = idx
        out_reach[:] = dk
        px /= dk[:, None]
        py /= dk[:, None]
        qv = q.reshape(-1, 2)
        nq = len(rows)
        bad = []
        for lo in range(0, nq, _FIT_CHUNK):
            hi = min(nq, lo + _FIT_CHUNK)
            b = self.fits(px[lo:hi], py[lo:hi], out_coef[lo:hi])
            if np.any(b) and not self.widen:
                raise not_determined(self.name, self.k, self.degree, qv[rows[lo:hi][b][0]])
            if self.widen:
                b = lebesgue_codes(b, out_coef[lo:hi], self.lebesgue) != 0
            if np.any(b):
                bad.append(lo + np.flatnonzero(b))
        return np.concatenate(bad) if bad else np.empty(0, dtype=np.int64)
