"""The least-squares rules through the compiled (numba) kernels: ``lsq``, ``lsqp``, ``lsqpa``.

Each computes what its numpy counterpart returns (:mod:`sphpetsc.fit.per_node`,
:mod:`sphpetsc.fit.per_particle`): for every query the k nearest source particles (ties
at equal squared distance broken by global id), the fit's coefficients and the reach, in
one compiled pass per query on one thread (:mod:`sphpetsc.fit.compiled_kernels`; the
search is :mod:`sphpetsc.neighbours.compiled`, over one
:class:`~sphpetsc.neighbours.cells.CellIndex` built per source set). The per-node rule
also builds whole rows of −Δ_h itself (:meth:`CompiledLeastSquares.assemble_chunk`,
:mod:`sphpetsc.fit.compiled_rows`). A stencil that no fit determines is flagged by the
kernels and turned here into the numpy path's one-line ``ValueError``, or widened as there
(:mod:`sphpetsc.fit.widening`). The numpy path stays the reference the tests compare
against; the cost per particle is measured in
docs/results/compiled_kernel/compiled_kernel.md.
"""

from __future__ import annotations

import numpy as np

from sphpetsc.fit.compiled_fits import fit_tables
from sphpetsc.fit.compiled_kernels import lsq_kernel, particle_kernel, sums_kernel
from sphpetsc.fit.compiled_rows import particle_rows_kernel, rows_kernel
from sphpetsc.fit.constants import LIMIT, QR_FROM
from sphpetsc.fit.monomials import n_monomials
from sphpetsc.fit.per_node import DEGREES
from sphpetsc.fit.per_particle import PerParticleLeastSquares, per_particle
from sphpetsc.fit.protocol import Interpolation, Interpolator, check_fit_arguments, grouped_queries
from sphpetsc.fit.widening import FINE, NOT_DETERMINED, not_determined, widen_rows, widened
from sphpetsc.neighbours.cells import CellIndex, build_cells
from sphpetsc.neighbours.compiled import first_radius_fallback
from sphpetsc.neighbours.constants import BLOCK_BETA, BLOCK_OCCUPANCY

__all__ = ["MAX_DEGREE", "CompiledLeastSquares", "CompiledPerParticle", "CompiledRowSums",
           "build_cells",
           "kernels", "lsq_around", "lsq_codes", "particle_around"]

MAX_DEGREE = DEGREES[-1]


def kernels() -> list:
    """The compiled kernels the rules call (for a count of their signatures)."""
    return [lsq_kernel, particle_kernel, particle_rows_kernel, rows_kernel, sums_kernel]


def _check_queries(name: str, cells: CellIndex, degree: int, k: int) -> None:
    if isinstance(degree, bool) or degree not in DEGREES:
        raise ValueError(f"{name} degree must be one of {list(DEGREES)}, got {degree!r}")
    if not n_monomials(degree) <= k <= len(cells.points):
        raise ValueError(f"{name}: k = {k} must lie between the number of monomials "
                         f"({n_monomials(degree)}) and the number of particles "
                         f"({len(cells.points)})")


def lsq_around(cells: CellIndex, degree: int, k: int, q: np.ndarray,
               valid: np.ndarray | None = None, beta: float = BLOCK_BETA,
               return_error: bool = False):
    """k nearest neighbours and least-squares coefficients of query points.

    Parameters
    ----------
    cells : CellIndex
        The source particles (:func:`~sphpetsc.neighbours.cells.build_cells`); at least
        ``k`` of them.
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
    res = lsq_codes(cells, degree, k, q, valid, beta)
    res[3] = res[3] != 0
    return tuple(res) if return_error else tuple(res[:4])


def lsq_codes(cells: CellIndex, degree: int, k: int, q: np.ndarray,
              valid: np.ndarray | None = None, beta: float = BLOCK_BETA,
              lebesgue: float = np.inf) -> list:
    """:func:`lsq_around` with the fits' codes (int8, :mod:`sphpetsc.fit.widening`: 1 not
    determined, 3 a Lebesgue constant Σ|c| above ``lebesgue``, 0 fine) for ``bad``, and
    the exactness errors: [indices, coefficients, reach, codes, errors]."""
    _check_queries("lsq_around", cells, degree, k)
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
    bad = np.empty(nq, dtype=np.int8)
    err = np.empty(nq)
    lsq_kernel(q, valid, int(degree), int(k), cells, float(beta),
               first_radius_fallback(cells, k, beta), fit_tables(degree), float(lebesgue),
               indices, coefs, reach, bad, err)
    return [indices, coefs, reach, bad, err]


def particle_around(cells: CellIndex, degree: int, k: int, centres: np.ndarray, q: np.ndarray,
                    valid: np.ndarray | None = None, beta: float = BLOCK_BETA,
                    lebesgue: float = np.inf):
    """One least-squares fit per centre, evaluated at that centre's query points.

    Parameters
    ----------
    cells : CellIndex
        The source particles; at least ``k`` of them.
    degree, k : int
        Degree of the fit (1 … 7, always Householder QR) and neighbours of each centre.
    centres : ndarray, shape (M, 2)
    q : ndarray, shape (M, P, 2)
        The query points of each centre.
    valid : ndarray of bool, shape (M, P), optional
    beta : float
        First block radius over the estimated k-th distance (speed only).
    lebesgue : float
        The bound on a fit's Σ|c| above which a centre is flagged 3.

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
    _check_queries("particle_around", cells, degree, k)
    centres, q, valid = grouped_queries(centres, q, valid)
    nq = int(valid.sum())
    indices = np.empty((nq, k), dtype=np.int64)
    coefs = np.zeros((nq, k))
    reach = np.empty(nq)
    bad = np.empty(len(centres), dtype=np.int8)
    particle_kernel(centres, q, valid, int(k), cells, float(beta),
                    first_radius_fallback(cells, k, beta), fit_tables(degree),
                    float(lebesgue), indices, coefs, reach, bad)
    return indices, coefs, reach, bad


class _CompiledFits:
    """What the compiled rules share: the arguments' checks and the cell index."""

    def __init__(self, points: np.ndarray, ids: np.ndarray, degree: int, k: int,
                 widen: bool):
        check_fit_arguments(self.name, degree, k, len(points), DEGREES)
        self.degree, self.k = int(degree), int(k)
        self.widen = bool(widen)
        # the cell index is built here, inside the caller's "neighbour search" stage; the
        # queries are fused with the fits, so they count as stencil: ``search_seconds`` (the
        # search time spent *inside* the stencil stage) stays 0
        self.cells = build_cells(points, ids, self.k, BLOCK_OCCUPANCY)
        self.points = np.asarray(points, dtype=float)

    def __call__(self, q: np.ndarray) -> Interpolation:
        q = np.asarray(q, dtype=float).reshape(-1, 2)
        return self.around(q, q[:, None, :])


class CompiledLeastSquares(_CompiledFits, Interpolator):
    """The least-squares rule ``lsq`` through the compiled kernel: a drop-in for
    :class:`~sphpetsc.fit.per_node.LeastSquaresInterpolator` (``__call__``, ``around``,
    the same widening rule), which also builds whole rows (:meth:`assemble_chunk`).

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
    lebesgue : float, optional
        With ``widen``: a fit whose Lebesgue constant Σ|c| exceeds this is refitted
        likewise, at most :data:`~sphpetsc.fit.constants.LEBESGUE_ROUNDS` times (default:
        no bound).
    """

    name = "lsq"

    def __init__(self, points: np.ndarray, ids: np.ndarray, degree: int = 3, k: int = 20,
                 widen: bool | None = None, lebesgue: float = np.inf):
        super().__init__(points, ids, degree, k, degree >= QR_FROM if widen is None else widen)
        self.lebesgue = float(lebesgue)
        self._slot = np.full(0, -1, dtype=np.int64)

    def around(self, centres: np.ndarray, q: np.ndarray, valid: np.ndarray | None = None
               ) -> Interpolation:
        """The interpolation of ``q[valid]`` (row-major), as the numpy path's ``around``.

        ``centres`` only gives the grouping's shape: each query's search is its own.
        """
        centres = np.asarray(centres, dtype=float).reshape(-1, 2)
        q = np.asarray(q, dtype=float).reshape(len(centres), -1, 2)
        idx, coef, reach, code, _ = lsq_codes(self.cells, self.degree, self.k, q, valid,
                                              lebesgue=self.lebesgue)
        bad = code == NOT_DETERMINED if not self.widen else code != FINE
        if bad.any():
            qv = q.reshape(-1, 2) if valid is None else q[np.asarray(valid, dtype=bool)]
            if not self.widen:
                raise not_determined(self.name, self.k, self.degree, qv[np.argmax(bad)])
            pos = np.flatnonzero(bad)
            idx, coef, reach = widen_rows(idx, coef, reach, pos, *widened(
                self._fit, qv[pos], self.k, len(self.points), self.name, self.degree))
        return Interpolation(idx, coef, reach)

    def _fit(self, k: int, q: np.ndarray):
        return lsq_codes(self.cells, self.degree, k, q, lebesgue=self.lebesgue)[:4]

    def assemble_chunk(self, rows: np.ndarray, xr: np.ndarray, q: np.ndarray,
                       valid: np.ndarray, w: np.ndarray, diag: np.ndarray,
                       scale: np.ndarray | None, is_bnd: np.ndarray, gvals: np.ndarray):
        """Rows of −Δ_h for one chunk in one compiled pass (:mod:`sphpetsc.fit.compiled_rows`).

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
        if len(self._slot) != len(gvals):
            self._slot = np.full(len(gvals), -1, dtype=np.int64)
        nmax = int(np.count_nonzero(valid)) * self.k + m
        counts = np.empty(m, dtype=np.int64)
        cols = np.empty(nmax, dtype=np.int32)
        vals = np.empty(nmax)
        rhs = np.empty(m)
        reach = np.empty(m)
        drop = scale is not None
        scale = np.ones(m) if scale is None else np.ascontiguousarray(scale, dtype=float)

        def c(a, dtype=float):
            return np.ascontiguousarray(a, dtype=dtype)

        done, nnz = rows_kernel(
            c(rows, np.int64), c(xr), c(q), c(valid, np.bool_), c(w), c(diag), scale, drop,
            self.widen, c(is_bnd, np.bool_), c(gvals), self.degree, self.k, self.cells,
            BLOCK_BETA, first_radius_fallback(self.cells, self.k, BLOCK_BETA),
            fit_tables(self.degree), self.lebesgue, self._slot, counts, cols, vals, rhs, reach)
        return done, counts[:done], cols[:nnz], vals[:nnz], rhs[:done], reach[:done]


class CompiledPerParticle(_CompiledFits, Interpolator):
    """The rule ``lsqp`` through the compiled kernel: one fit per centre over its k nearest,
    evaluated at every query of that centre (:func:`particle_around`) and anchored at the
    centre's particle like the numpy path; a drop-in for
    :class:`~sphpetsc.fit.per_particle.PerParticleLeastSquares`.

    A centre whose k nearest do not determine the polynomial, or whose fit disk (radius
    d_k) does not reach its farthest query, is refitted to its ⌈1.5 k'⌉ nearest until both
    hold (``widen``, default on; off: ``ValueError``).
    """

    name = "lsqp"
    #: every node of a row gets the same neighbour list (the stencil merges them)
    shared_rows = True

    def __init__(self, points: np.ndarray, ids: np.ndarray, degree: int = 3, k: int = 20,
                 widen: bool | None = True, anchor: bool = False, lebesgue: float = np.inf):
        self.name = "lsqpa" if anchor else "lsqp"
        super().__init__(points, ids, degree, k, True if widen is None else widen)
        self.lebesgue = float(lebesgue)
        self.anchor = bool(anchor)
        # whole rows in one pass (one functional per row); the anchored rule has none
        self.assemble_chunk = None if self.anchor else self._assemble_rows

    def around(self, centres: np.ndarray, q: np.ndarray, valid: np.ndarray | None = None
               ) -> Interpolation:
        """The interpolation of ``q[valid]`` (row-major), one fit per row of ``centres``."""
        centres, q, valid = grouped_queries(centres, q, valid)
        return per_particle(self._fit, self.points, centres, q, valid, self.k, self.widen,
                            self.name, self.degree, self.anchor)

    def _assemble_rows(self, rows: np.ndarray, xr: np.ndarray, q: np.ndarray,
                       valid: np.ndarray, w: np.ndarray, diag: np.ndarray,
                       scale: np.ndarray | None, is_bnd: np.ndarray, gvals: np.ndarray):
        """Rows of −Δ_h for one chunk in one compiled pass, a fit and one functional per
        row (:func:`~sphpetsc.fit.compiled_rows.particle_rows_kernel`): the arguments and
        results of :meth:`CompiledLeastSquares.assemble_chunk` (``done`` < m: the row
        ``done`` is one that no fit determines, for the general path to report)."""
        m = valid.shape[0]
        drop = scale is not None
        scale = np.ones(m) if scale is None else np.ascontiguousarray(scale, dtype=float)

        def c(a, dtype=float):
            return np.ascontiguousarray(a, dtype=dtype)

        rows, xr, q, valid = c(rows, np.int64), c(xr), c(q), c(valid, np.bool_)
        w, diag, is_bnd, gvals = c(w), c(diag), c(is_bnd, np.bool_), c(gvals)
        counts, rhs, reach = np.empty(m, dtype=np.int64), np.empty(m), np.empty(m)
        cap = m * (self.k + 1) + 64
        cols, vals = np.empty(cap, dtype=np.int32), np.empty(cap)
        fallback = first_radius_fallback(self.cells, self.k, BLOCK_BETA)
        lo = nnz = 0
        while True:
            done, used, failed = particle_rows_kernel(
                rows[lo:], xr[lo:], q[lo:], valid[lo:], w[lo:], diag[lo:], scale[lo:], drop,
                self.widen, is_bnd, gvals, self.k, self.cells, BLOCK_BETA, fallback,
                fit_tables(self.degree), self.lebesgue, counts[lo:], cols[nnz:],
                vals[nnz:], rhs[lo:], reach[lo:])
            lo, nnz = lo + done, nnz + used
            if lo == m or failed:
                break
            # widened rows filled the room: grow it for the rest
            cap = nnz + (m - lo) * (self.k + 1) + 2 * (len(cols) - nnz) + 1024
            cols2, vals2 = np.empty(cap, dtype=np.int32), np.empty(cap)
            cols2[:nnz], vals2[:nnz] = cols[:nnz], vals[:nnz]
            cols, vals = cols2, vals2
        return lo, counts[:lo], cols[:nnz], vals[:nnz], rhs[:lo], reach[:lo]

    def _fit(self, k, c, qc, vc):
        return particle_around(self.cells, self.degree, k, c, qc, vc, lebesgue=self.lebesgue)


class CompiledRowSums(PerParticleLeastSquares):
    """The rule ``lsqp`` in any dimension with its row sums compiled: the numpy rule
    (:class:`~sphpetsc.fit.per_particle.PerParticleLeastSquares`: its KD-tree search,
    refits and :meth:`around`) whose fits and row sums
    (:meth:`~sphpetsc.fit.per_particle.PerParticleLeastSquares.row_sums`, what the stencil
    asks of a 3D rule) run in :func:`~sphpetsc.fit.compiled_kernels.sums_kernel`: the same
    QR as the 2D kernels, on z (d, k)."""

    def _fit_sums(self, k: int, z: np.ndarray, e: np.ndarray, v: np.ndarray, w: np.ndarray):
        s = len(z)
        val, leb = np.empty((s, k)), np.empty(s)
        sing = np.empty(s, dtype=np.bool_)
        sums_kernel(np.ascontiguousarray(np.transpose(z, (0, 2, 1))), np.ascontiguousarray(e),
                    np.ascontiguousarray(v, dtype=np.bool_), np.ascontiguousarray(w, dtype=float),
                    fit_tables(self.degree, z.shape[2]),
                    float(min(self.lebesgue, LIMIT)), val, leb, sing)
        return val, leb, sing
