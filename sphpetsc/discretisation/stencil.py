"""Rows of the discrete operator −Δ (METHOD.md eq. 14–15, with the corrected sign).

For interior particle i with smoothing length h_i and the off-centre nodes ξ_j of the
circle rule, x_ij = x_i + h_i ξ_j and w_ij = B_j w(ρ_j) / h_i², w the scheme's kernel
(:func:`sphpetsc.discretisation.kernels.node_weights`; the paper's is Brookshaw's, w = 24 (1 − ρ²)):

    Δu(x_i) ≈ Σ_j w_ij (u(x_ij) − u_i),    u(x_ij) ≈ Σ_m c_ijm u_m.

The assembled system is A u = b with A = −Δ_h (positive diagonal, the form AMG expects):

    A_ii = Σ_j w_ij − (self-coefficients),  A_im = −Σ_j w_ij c_ijm  (m interior),
    b_i  = −f(x_i) + Σ_j w_ij Σ_{m ∈ ∂D} c_ijm g_m + Σ_{j: x_ij ∈ ∂D} w_ij g(x_ij).

h_i is the scheme's smoothing-length rule (``Scheme.smoothing``: the global h = κ·dx or
a local one, :mod:`sphpetsc.discretisation.smoothing`); near ∂D the scheme's boundary rule
(:data:`NEAR_BOUNDARY`, by ``Scheme.boundary``) caps it; the paper's shrink rule
h_i = min(h, dist(x_i, ∂D)/ρ_max) keeps every x_ij in D, and the outermost may lie on ∂D,
where it takes g directly.

Row scaling (ours): by default each row is divided by W_i = Σ_j |w_ij| (|w|: the weights
of a moment-corrected kernel change sign), so for Brookshaw's positive weights it reads
u_i − Σ_j (w_ij/W_i) Σ_m c_ijm u_m = −f_i/W_i + …: unit diagonal (before self-terms), the
same solution. The shrink rule makes W_i ∝ 1/h_i² grow without bound near ∂D, and GMRES
on unscaled rows needs many more iterations (docs/results/stencil/stencil.md).
``row_scaling="none"`` assembles the plain −Δ_h; ``LocalRows.scale`` holds the factors
either way.

Poor rows (ours): a least-squares row whose diagonal is not positive, or whose
off-diagonal weight Σ_{m≠i} |a_im| exceeds :data:`POOR_ROW_RATIO` times it, is made again
from fits to ⌈1.5 k⌉ neighbours, up to :data:`WIDEN_ROUNDS` times, and the better row is
kept. The test reads the row alone, so the result is the same on any number of ranks (its
reach grows with the fit). Clumps and voids of uniform random particles give such rows;
Halton, grid and jitter particles none (docs/results/particle_sets/particle_sets.md).

Points are (n, d), d = 2 or 3, the domain's: the scheme is taken in that dimension
(:meth:`~sphpetsc.discretisation.schemes.Scheme.in_dimension`), so a row's quadrature is
the circle rule in 2D and the ball rule of the same degree in 3D, with the kernel's
weights of that dimension (:meth:`~sphpetsc.discretisation.schemes.Scheme.row_nodes`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import scipy.sparse as sp

from sphpetsc.discretisation.quality import POOR_ROW_RATIO, row_quality
from sphpetsc.discretisation.schemes import Scheme
from sphpetsc.discretisation.smoothing import (
    NEAR_BOUNDARY,
    OUTSIDE_NODES,
    row_smoothing_lengths,
    smoothing_lengths,
)
from sphpetsc.fit.interpolation import LEAST_SQUARES, make_interpolator
from sphpetsc.fit.protocol import Interpolation, Interpolator
from sphpetsc.geometry.protocol import Domain
from sphpetsc.problems.problem import Problem

__all__ = ["NEAR_BOUNDARY", "LocalRows", "assemble_rows", "replace_rows",
           "scheme_interpolator", "smoothing_lengths"]

_ROW_CHUNK = 1 << 11  # rows per vectorised batch (bounds temporary memory)
_ON_BOUNDARY = 1e-9  # relative to h_i: a quadrature point this close to ∂D is on ∂D


@dataclass
class LocalRows:
    """Rows of A = −Δ_h for a subset of interior particles, in CSR form.

    Attributes
    ----------
    rows : ndarray (m,)
        Indices, into the particle arrays given, of the particles whose rows these are.
    indptr, indices, data : ndarray
        CSR of the rows; ``indices`` are indices into the particle arrays given (interior
        particles only; boundary contributions are in ``rhs``), sorted within each row.
    rhs : ndarray (m,)
        b_i, with the known boundary values moved in.
    h : ndarray (m,)
        Smoothing length h_i of each row.
    reach : ndarray (m,)
        Radius around x_i within which particles influence row i; a holder of every
        particle within ``reach`` of x_i computes the same row as a holder of all particles.
    scale : ndarray (m,)
        The factor each row of −Δ_h (and its rhs) was multiplied by (1 without scaling).
    quality : (ndarray, ndarray) or None
        :func:`row_quality` of these rows where the assembly already computed it (the
        least-squares schemes' poor-row test), else None.
    search_seconds : float
        Time spent in neighbour queries while these rows were assembled (the pipeline's
        profile: the interpolator's :attr:`~sphpetsc.fit.protocol.Interpolator.search_seconds`).
    """

    rows: np.ndarray
    indptr: np.ndarray
    indices: np.ndarray
    data: np.ndarray
    rhs: np.ndarray
    h: np.ndarray
    reach: np.ndarray
    scale: np.ndarray | None = None
    quality: tuple[np.ndarray, np.ndarray] | None = None
    search_seconds: float = 0.0

    @property
    def nnz(self) -> int:
        return int(self.indptr[-1])

    def to_scipy(self, n_columns: int) -> sp.csr_matrix:
        return sp.csr_matrix((self.data, self.indices, self.indptr),
                             shape=(len(self.rows), n_columns))


def assemble_rows(
    points: np.ndarray,
    boundary: np.ndarray,
    ids: np.ndarray,
    rows: np.ndarray,
    domain: Domain,
    problem: Problem,
    scheme: Scheme,
    spacing: float,
    workers: int = 1,
    interpolator: Interpolator | None = None,
    row_scaling: str = "unit",
) -> LocalRows:
    """Rows of −Δ_h for the interior particles ``rows``.

    Parameters
    ----------
    points : ndarray (n, d)
        All particles the rows may use (on a rank: its own and its halo).
    boundary : ndarray of bool (n,)
        True for boundary particles (known values).
    ids : ndarray (n,)
        Global particle ids (tie-breaking must not depend on storage order).
    rows : ndarray (m,)
        Indices of the interior particles whose rows to assemble.
    domain, problem, scheme
        What to solve and how.
    spacing : float
        The mean particle spacing dx; h = scheme.kappa · dx.
    workers : int
        Threads for the KD-tree queries (1 under MPI).
    interpolator : Interpolator, optional
        A prebuilt interpolator over ``points`` (else one is made,
        :func:`scheme_interpolator`). It is given each row's quadrature points grouped by
        row (``around``), which lets it share one search (or one fit) per row.
    row_scaling : {'unit', 'none'}
        Divide each row by Σ_j w_ij (default) or assemble −Δ_h as it is.

    Returns
    -------
    LocalRows
    """
    if row_scaling not in ("unit", "none"):
        raise ValueError(f"row_scaling must be 'unit' or 'none', got {row_scaling!r}")
    points = np.asarray(points, dtype=float)
    rows = np.asarray(rows, dtype=np.int64)
    boundary = np.asarray(boundary, dtype=bool)
    if np.any(boundary[rows]):
        raise ValueError("assemble_rows: rows must be interior particles")
    scheme = scheme.in_dimension(points.shape[1])
    rule = scheme.rule
    h, h_reach = row_smoothing_lengths(points, ids, rows, domain, scheme.smoothing,
                                       scheme.boundary, scheme.kappa * spacing, scheme.kappa,
                                       rule.rho_max, workers)
    if np.any(h <= 0):
        raise ValueError("assemble_rows: an interior particle lies on or outside ∂D")
    if interpolator is None:
        interpolator = scheme_interpolator(scheme, points, ids, spacing, workers, domain.bounds)
    args = (points, boundary, ids, domain, problem, scheme, row_scaling)
    out = _assemble(*args, rows, h, h_reach, interpolator)
    if scheme.interpolation not in LEAST_SQUARES:
        return out
    # rows that came out poor are made again from wider fits (module docstring)
    out.quality = row_quality(out)
    k = scheme.neighbours
    for _ in range(WIDEN_ROUNDS):
        ratio = out.quality[1]
        todo = np.flatnonzero(~(ratio <= POOR_ROW_RATIO))
        k = min(len(points) - 1, -(-3 * k // 2))
        if not len(todo) or k < scheme.neighbours:
            break
        wide = scheme_interpolator(scheme, points, ids, spacing, workers, domain.bounds, k)
        sub = _assemble(*args, rows[todo], h[todo], h_reach[todo], wide)
        sub.quality = row_quality(sub)
        better = sub.quality[1] < ratio[todo]  # a widened row replaces a poor one if better
        out = replace_rows(out, todo[better], sub, np.flatnonzero(better), in_place=True)
    return out


def scheme_interpolator(scheme: Scheme, points: np.ndarray, ids: np.ndarray, spacing: float,
                        workers: int = 1, bounds=None, neighbours: int | None = None):
    """The interpolator of ``scheme`` over ``points`` (its rule, degree, neighbours — or
    ``neighbours`` — and Lebesgue bound), in the points' dimension."""
    scheme = scheme.in_dimension(np.shape(points)[1])
    return make_interpolator(scheme.interpolation, points, ids, spacing, scheme.degree,
                             scheme.neighbours if neighbours is None else neighbours, workers,
                             bounds=bounds, lebesgue=scheme.lebesgue)


#: Rounds of widening for poor rows: k → ⌈1.5 k⌉ each (30 → 45 → 68 → 102 neighbours).
WIDEN_ROUNDS = 3


def replace_rows(base: LocalRows, pos: np.ndarray, sub: LocalRows | None = None,
                 which: np.ndarray | None = None, in_place: bool = False) -> LocalRows:
    """``base`` with its rows ``pos`` (ascending) replaced by the rows ``which`` of ``sub``
    (default: all of them, in order) — the same particles' rows, made otherwise: from wider
    fits, or on a larger halo.

    Every per-row array (rhs, h, reach, scale, quality) follows the rows. The kept rows are
    copied run by run between the replaced ones, so nothing but the result and its inputs
    is held (no arrays of entry positions: at 10^6 particles those set the halo merge's
    peak); ``base`` itself comes back when nothing is replaced. With ``in_place`` (a
    caller that drops ``base``) the kept runs move inside ``base``'s own arrays, which are
    resized, and ``base`` is returned changed: no second copy of the rows at any time.

    Examples
    --------
    >>> base = LocalRows(np.arange(3), np.array([0, 2, 3, 5]), np.array([0, 1, 1, 0, 2]),
    ...                  np.array([1., 2., 3., 4., 5.]), np.zeros(3), np.ones(3),
    ...                  np.ones(3))
    >>> sub = LocalRows(np.array([1]), np.array([0, 2]), np.array([0, 1]),
    ...                 np.array([7., 8.]), np.array([9.]), np.array([2.]), np.array([3.]))
    >>> out = replace_rows(base, np.array([1]), sub)
    >>> out.indptr.tolist(), out.data.tolist(), out.rhs.tolist()
    ([0, 2, 4, 6], [1.0, 2.0, 7.0, 8.0, 4.0, 5.0], [0.0, 9.0, 0.0])
    >>> replace_rows(base, np.array([1]), sub, in_place=True).data.tolist()
    [1.0, 2.0, 7.0, 8.0, 4.0, 5.0]
    """
    pos = np.asarray(pos, dtype=np.int64)
    if sub is None or not len(pos):
        return base
    which = np.arange(len(pos)) if which is None else np.asarray(which, dtype=np.int64)
    counts = np.diff(base.indptr)
    counts[pos] = np.diff(sub.indptr)[which]
    indptr = np.zeros(len(counts) + 1, dtype=base.indptr.dtype)
    np.cumsum(counts, out=indptr[1:])
    bp, sp = base.indptr, sub.indptr
    # the kept runs of rows: base's entries src[r]..src[r] + size[r] go to dst[r]
    first = np.r_[0, pos + 1]
    last = np.r_[pos, len(counts)]
    src, dst, size = bp[first], indptr[first], bp[last] - bp[first]
    in_place = in_place and base.indices.flags.owndata and base.data.flags.owndata
    if in_place:
        indices, data = base.indices, base.data
        total = int(indptr[-1])
        if total > len(data):
            indices.resize(total, refcheck=False)
            data.resize(total, refcheck=False)
        # runs moving left in ascending order, then those moving right in descending
        # order: no run is written over another's entries before they moved
        shift = dst - src
        left = np.flatnonzero(shift < 0)
        right = np.flatnonzero(shift > 0)[::-1]
        for r in np.r_[left, right].tolist():
            _move(indices, data, int(src[r]), int(dst[r]), int(size[r]))
    else:
        indices = np.empty(int(indptr[-1]), dtype=base.indices.dtype)
        data = np.empty(int(indptr[-1]), dtype=base.data.dtype)
        for a, d, n in zip(src.tolist(), dst.tolist(), size.tolist()):
            indices[d:d + n] = base.indices[a:a + n]
            data[d:d + n] = base.data[a:a + n]
    for p, w in zip(pos.tolist(), which.tolist()):  # the new rows
        a, b, d = sp[w], sp[w + 1], indptr[p]
        indices[d:d + b - a] = sub.indices[a:b]
        data[d:d + b - a] = sub.data[a:b]
    if in_place and int(indptr[-1]) < len(data):
        indices.resize(int(indptr[-1]), refcheck=False)
        data.resize(int(indptr[-1]), refcheck=False)
    fields: dict = {}
    for name in ("rhs", "h", "reach", "scale"):
        value = getattr(base, name)
        if value is not None:
            value = value if in_place else value.copy()
            value[pos] = getattr(sub, name)[which]
        fields[name] = value
    quality = None
    if base.quality is not None and sub.quality is not None:
        quality = tuple(a if in_place else a.copy() for a in base.quality)
        for a, b in zip(quality, sub.quality):
            a[pos] = b[which]
    if not in_place:
        return replace(base, indptr=indptr, indices=indices, data=data, quality=quality,
                       **fields)
    base.indptr, base.indices, base.data, base.quality = indptr, indices, data, quality
    for name, value in fields.items():
        setattr(base, name, value)
    return base


#: Entries per step of :func:`_move` (bounds the temporary of an overlapping copy).
_MOVE_CHUNK = 1 << 20


def _move(indices: np.ndarray, data: np.ndarray, src: int, dst: int, n: int) -> None:
    """Entries src..src + n − 1 of both arrays to dst.., a chunk at a time in the
    direction of the move, so a chunk's source is never overwritten before it is read."""
    starts = range(0, n, _MOVE_CHUNK)
    for a in (starts if dst < src else reversed(starts)):
        b = min(n, a + _MOVE_CHUNK)
        indices[dst + a:dst + b] = indices[src + a:src + b]
        data[dst + a:dst + b] = data[src + a:src + b]


def _node_reach(xi: np.ndarray) -> float:
    """ρ + _ON_BOUNDARY for the row nodes ``xi`` (ρ of the farthest), with room for
    rounding: a row farther than h_i times this from ∂D has no node on it."""
    return (float(np.sqrt((xi**2).sum(axis=1)).max()) + _ON_BOUNDARY) * (1 + 1e-6)


def _nodes_on_boundary(domain, q: np.ndarray, dist: np.ndarray, h: np.ndarray,
                       node_reach: float, outside_ok: bool) -> np.ndarray:
    """(m, nq) mask of the nodes ``q`` (m, nq, d) of rows at signed distance ``dist`` from
    ∂D, smoothing lengths ``h``, that lie on ∂D (within _ON_BOUNDARY·h_i; with
    ``outside_ok`` also the nodes outside D, which the fit values).

    A node is within h_i·ρ of x_i and the signed distance is 1-Lipschitz, so only a row
    with dist(x_i) ≤ h_i (ρ + _ON_BOUNDARY) = h_i·``node_reach`` can have such a node: the
    distance is evaluated at those rows' nodes only (it was 5 % of the stencil at all).
    """
    m, nq = q.shape[:2]
    on_bnd = np.zeros((m, nq), dtype=bool)
    near = np.flatnonzero(dist <= h * node_reach)
    if len(near):
        dq = domain.distance(q[near].reshape(-1, q.shape[2]))
        if outside_ok:
            dq = np.abs(dq)
        on_bnd[near] = (dq <= _ON_BOUNDARY * np.repeat(h[near], nq)).reshape(len(near), nq)
    return on_bnd


def _assemble(points, boundary, ids, domain, problem, scheme, row_scaling, rows, h, h_reach,
              interpolator) -> LocalRows:
    """The rows ``rows`` (smoothing lengths ``h``, their reach ``h_reach``) from the fits of
    ``interpolator`` (see :func:`assemble_rows`)."""
    rule = scheme.rule
    xi, wq = scheme.row_nodes()  # the centre adds nothing: u(x_i) − u_i = 0
    nq = len(xi)
    outside_ok = scheme.boundary in OUTSIDE_NODES
    n = len(points)
    if n >= 2**31 - 1:
        raise ValueError("assemble_rows: more than 2^31 particles on one rank; use more ranks")
    # boundary values, and a padding column n (no particle) with g = 0
    gvals = np.zeros(n + 1)
    gvals[:n][boundary] = problem.boundary_values(points[boundary])
    is_bnd = np.append(boundary, True)
    f = problem.rhs(points[rows])
    m_all = len(rows)
    scale = h**2 / np.abs(wq).sum() if row_scaling == "unit" else np.ones(m_all)  # 1/Σ|w_ij|

    rhs = -f
    reach = np.empty(m_all)
    csr = _CsrBuilder(m_all)
    d_rows = domain.distance(points[rows])
    node_reach = _node_reach(xi)
    # an interpolator that assembles whole rows itself (the compiled per-node rule); it
    # stops before a row with a fit to widen, which then takes the general path below
    fused = interpolator.assemble_chunk
    lo = 0
    general_to = 0  # rows below this take the general path (the fused pass stopped there)
    while lo < m_all:
        hi = general_to if lo < general_to else min(m_all, lo + _ROW_CHUNK)
        r = rows[lo:hi]
        m = hi - lo
        hr = h[lo:hi]
        xr = points[r]
        q = xr[:, None, :] + hr[:, None, None] * xi[None, :, :]  # (m, nq, d)
        w = wq[None, :] / hr[:, None] ** 2  # (m, nq)
        on_bnd = _nodes_on_boundary(domain, q, d_rows[lo:hi], hr, node_reach, outside_ok)
        inner = ~on_bnd
        gsum = None
        if np.any(on_bnd):  # a node on ∂D takes g there
            gq = np.zeros((m, nq))
            gq[on_bnd] = w[on_bnd] * problem.boundary_values(domain.project(q[on_bnd]))
            gsum = gq.sum(axis=1)
        if fused is not None and lo >= general_to:
            # the compiled per-node rule: whole rows in one pass, up to a fit to widen
            done, counts, ccols, cvals, drhs, rq_max = fused(
                r, xr, q, inner, w, w.sum(axis=1),
                scale[lo:hi] if row_scaling == "unit" else None, is_bnd, gvals)
            b = lo + done
            if gsum is not None:
                rhs[lo:b] += gsum[:done]
            rhs[lo:b] -= drhs
            reach[lo:b] = np.maximum(np.maximum(rq_max, hr[:done] * rule.rho_max),
                                     h_reach[lo:b])
            csr.append(counts, ccols, cvals)
            general_to = b + 1 if done < m else 0  # row b: the general path, alone
            lo = b
            continue
        if gsum is not None:
            rhs[lo:hi] += gsum
        # 3D per-particle fits sum a row's nodes themselves: one solve per row, not per node
        row_sums = interpolator.row_sums if xr.shape[1] == 3 else None
        if row_sums is not None and inner.any(axis=1).all():
            itp = Interpolation(*row_sums(xr, q, inner, w))  # a row per centre, reach per node
            merged = itp.indices, -itp.coefficients
        else:
            itp = interpolator.around(xr, q, inner)
            merged = _shared_row(itp, inner, w) if interpolator.shared_rows else None
        mq = itp.indices.shape[1]
        if merged is not None:
            # one neighbour list per row (a per-particle fit): Σ_j w_ij c_ijm summed here,
            # k + 1 entries per row instead of nq·k scattered and sorted
            crow, vrow = merged
            cols = np.full((m, mq + 1), n, dtype=np.int64)
            vals = np.zeros((m, mq + 1))
            cols[:, :-1] = crow
            vals[:, :-1] = vrow
        else:
            # entries of row i in one line: query j at j·mq … j·mq + mq − 1, the diagonal last
            width = nq * mq + 1
            cols = np.full((m, width), n, dtype=np.int64)
            vals = np.zeros((m, width))
            cq = cols[:, :-1].reshape(m, nq, mq)
            vq = vals[:, :-1].reshape(m, nq, mq)
            if inner.all():
                cq[...] = itp.indices.reshape(m, nq, mq)
                np.multiply(itp.coefficients.reshape(m, nq, mq), -w[:, :, None], out=vq)
            else:
                cq[inner] = itp.indices
                vq[inner] = -w[inner][:, None] * itp.coefficients  # A_im = −w c
        # per-query reach, grown by the distance of the query from its particle
        rq = np.zeros((m, nq))
        dq = (q - xr[:, None, :])[inner]
        rq[inner] = itp.reach + _lengths(dq)
        reach[lo:hi] = np.maximum(np.maximum(rq.max(axis=1), hr * rule.rho_max),
                                  h_reach[lo:hi])
        # boundary particles carry known values: to the right-hand side
        bcol = is_bnd[cols]
        bi, bj = np.nonzero(bcol)
        rhs[lo:hi] -= np.bincount(bi, weights=vals[bi, bj] * gvals[cols[bi, bj]], minlength=m)
        cols[bcol] = n
        vals[bcol] = 0.0
        cols[:, -1] = r
        vals[:, -1] = w.sum(axis=1)  # Σ_j w_ij (all nodes, incl. ∂D)
        csr.add(cols, vals, n, scale[lo:hi] if row_scaling == "unit" else None)
        lo = hi
    rhs *= scale
    indptr, indices, data = csr.finish()
    return LocalRows(rows=rows, indptr=indptr, indices=indices, data=data, rhs=rhs, h=h,
                     reach=reach, scale=scale)


def _lengths(v: np.ndarray) -> np.ndarray:
    """|v| of each row of v (m, d) (``hypot`` in 2D, as every rank computes it)."""
    if v.shape[1] == 2:
        return np.hypot(v[:, 0], v[:, 1])
    return np.sqrt(np.einsum("ij,ij->i", v, v))


def _shared_row(itp, inner: np.ndarray, w: np.ndarray):
    """(columns (m, M), values (m, M)) of rows whose valid nodes all share one neighbour
    list (``itp`` from an interpolator with ``shared_rows``): values −Σ_j w_ij c_ijm. None
    when a row has no valid node or the lists differ (then the general path runs)."""
    cnt = inner.sum(axis=1)
    if not len(cnt) or cnt.min() == 0:
        return None
    start = np.cumsum(cnt) - cnt
    crow = itp.indices[start]
    if not np.array_equal(itp.indices, np.repeat(crow, cnt, axis=0)):
        return None
    wc = itp.coefficients * -w[inner][:, None]  # A_im = −w c, node by node
    return crow, np.add.reduceat(wc, start, axis=0)


class _CsrBuilder:
    """CSR rows appended chunk by chunk, duplicates summed and columns sorted per row.

    The arrays grow in place (``ndarray.resize``), sized from the first chunk, so the rows
    are written once into their final storage."""

    def __init__(self, m: int):
        self.m = m
        self.indptr = np.zeros(m + 1, dtype=np.int64)
        self.row = 0
        self.nnz = 0
        # int32 columns: half the memory of the largest array of the pre-solve
        self.indices = np.empty(0, dtype=np.int32)
        self.data = np.empty(0)

    def _reserve(self, need: int, per_row: float) -> None:
        if need <= len(self.data):
            return
        if self.nnz == 0:  # first chunk: room for every row at its density, + 5 %
            cap = max(need, int(1.05 * per_row * self.m) + 64)
            self.indices = np.empty(cap, dtype=np.int32)
            self.data = np.empty(cap)
        else:
            cap = max(need, int(1.25 * len(self.data)))
            self.indices.resize(cap, refcheck=False)
            self.data.resize(cap, refcheck=False)

    def add(self, cols: np.ndarray, vals: np.ndarray, pad: int,
            scale: np.ndarray | None = None) -> None:
        """Append rows given as entries (m, W): columns ``cols`` (``pad`` = unused, value
        0) and values ``vals``; equal columns of a row are summed. With ``scale`` (m,),
        row i is multiplied by scale[i] after the sums, and entries that are then exactly
        zero are dropped (as the product diag(scale)·A did)."""
        m, width = cols.shape
        bits = max(1, int(width - 1).bit_length())
        # sort each row by (column, position): the key's float64 view sorts the same
        # (non-negative, below 2⁶²) and faster
        key = cols << bits
        key |= np.arange(width, dtype=np.int64)
        key.view(np.float64).sort(axis=1)
        pos = key & np.int64((1 << bits) - 1)
        pos += (np.arange(m, dtype=np.int64) * width)[:, None]
        v = vals.ravel()[pos.ravel()]
        key >>= bits  # the columns, sorted within each row
        first = np.empty((m, width), dtype=bool)
        first[:, 0] = True
        np.not_equal(key[:, 1:], key[:, :-1], out=first[:, 1:])
        first &= key != pad
        starts = np.flatnonzero(first)
        counts = np.count_nonzero(first, axis=1)
        # a run of equal columns is summed up to the next start (pads carry 0)
        sums = np.add.reduceat(v, starts)
        cols_u = key.ravel()[starts]
        if scale is not None:
            sums *= np.repeat(scale, counts)
            zero = sums == 0.0
            if np.any(zero):
                counts -= np.bincount(starts[zero] // width, minlength=m)
                keep = ~zero
                cols_u, sums = cols_u[keep], sums[keep]
        self.append(counts, cols_u, sums)

    def append(self, counts: np.ndarray, cols: np.ndarray, vals: np.ndarray) -> None:
        """Append rows already merged: ``counts`` (m,) entries per row, their sorted
        unique columns ``cols`` and final values ``vals`` (nnz,), row after row."""
        m = len(counts)
        a = self.nnz
        b = a + len(vals)
        self._reserve(b, len(vals) / max(m, 1))
        self.indices[a:b] = cols
        self.data[a:b] = vals
        np.cumsum(counts, out=self.indptr[self.row + 1:self.row + m + 1])
        self.indptr[self.row + 1:self.row + m + 1] += a
        self.row += m
        self.nnz = b

    def finish(self):
        self.indices.resize(self.nnz, refcheck=False)
        self.data.resize(self.nnz, refcheck=False)
        return self.indptr, self.indices, self.data
