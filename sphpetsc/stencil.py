"""Rows of the discrete operator −Δ (METHOD.md eq. 14–15, with the corrected sign).

For interior particle i with smoothing length h_i and the off-centre nodes ξ_j of the
circle rule, x_ij = x_i + h_i ξ_j and w_ij = 24 B_j (1 − ρ_j²) / h_i²:

    Δu(x_i) ≈ Σ_j w_ij (u(x_ij) − u_i),    u(x_ij) ≈ Σ_m c_ijm u_m.

The assembled system is A u = b with A = −Δ_h (positive diagonal, the form AMG expects):

    A_ii = Σ_j w_ij − (self-coefficients),  A_im = −Σ_j w_ij c_ijm  (m interior),
    b_i  = −f(x_i) + Σ_j w_ij Σ_{m ∈ ∂D} c_ijm g_m + Σ_{j: x_ij ∈ ∂D} w_ij g(x_ij).

Near ∂D the paper's shrink rule sets h_i = min(h, dist(x_i, ∂D)/ρ_max), so every x_ij lies
in D and the outermost may lie on ∂D, where it takes g directly.

Row scaling (ours): by default each row is divided by W_i = Σ_j w_ij, so it reads
u_i − Σ_j (w_ij/W_i) Σ_m c_ijm u_m = −f_i/W_i + …: unit diagonal (before self-terms), the
same solution. The shrink rule makes W_i ∝ 1/h_i² grow without bound near ∂D; unscaled
rows then differ by (h/h_i)², and GMRES on the true residual needed 108 instead of 14
iterations (25,600 Halton particles, rtol 1e-12). ``row_scaling="none"`` assembles the
plain −Δ_h; ``LocalRows.scale`` holds the factors either way.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .domain import Domain
from .interpolation import make_interpolator
from .problems import Problem
from .quadrature import circle_rule
from .schemes import Scheme

__all__ = ["LocalRows", "assemble_rows", "smoothing_lengths"]

_ROW_CHUNK = 1 << 14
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
    """

    rows: np.ndarray
    indptr: np.ndarray
    indices: np.ndarray
    data: np.ndarray
    rhs: np.ndarray
    h: np.ndarray
    reach: np.ndarray
    scale: np.ndarray | None = None

    @property
    def nnz(self) -> int:
        return int(self.indptr[-1])

    def to_scipy(self, n_columns: int) -> sp.csr_matrix:
        return sp.csr_matrix((self.data, self.indices, self.indptr),
                             shape=(len(self.rows), n_columns))


def smoothing_lengths(points: np.ndarray, domain: Domain, h: float, rho_max: float) -> np.ndarray:
    """The paper's shrink rule: h_i = min(h, dist(x_i, ∂D) / ρ_max)."""
    return np.minimum(h, domain.distance(points) / rho_max)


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
    interpolator=None,
    row_scaling: str = "unit",
) -> LocalRows:
    """Rows of −Δ_h for the interior particles ``rows``.

    Parameters
    ----------
    points : ndarray (n, 2)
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
    interpolator : optional
        A prebuilt interpolator over ``points`` (else one is made).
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
    if np.any(boundary[rows]):
        raise ValueError("assemble_rows: rows must be interior particles")
    rule = circle_rule(scheme.quadrature)
    xi = rule.points[1:]  # the centre adds nothing: u(x_i) − u_i = 0
    wq = 24.0 * rule.weights[1:] * (1.0 - rule.radii[1:] ** 2)
    nq = len(xi)
    h = smoothing_lengths(points[rows], domain, scheme.kappa * spacing, rule.rho_max)
    if np.any(h <= 0):
        raise ValueError("assemble_rows: an interior particle lies on or outside ∂D")
    if interpolator is None:
        interpolator = make_interpolator(
            scheme.interpolation, points, ids, spacing, scheme.degree, scheme.neighbours, workers,
            bounds=domain.bounds,
        )
    gvals = np.zeros(len(points))
    gvals[boundary] = problem.boundary_values(points[boundary])
    f = problem.rhs(points[rows])

    blocks, rhs_parts, reach_parts = [], [], []
    for lo in range(0, len(rows), _ROW_CHUNK):
        hi = min(len(rows), lo + _ROW_CHUNK)
        r = rows[lo:hi]
        m = hi - lo
        hr = h[lo:hi]
        q = points[r][:, None, :] + hr[:, None, None] * xi[None, :, :]  # (m, nq, 2)
        q = q.reshape(-1, 2)
        w = (wq[None, :] / hr[:, None] ** 2).reshape(-1)  # (m·nq,)
        qrow = np.repeat(np.arange(m), nq)
        on_bnd = domain.distance(q) <= _ON_BOUNDARY * np.repeat(hr, nq)
        rhs = -f[lo:hi].copy()
        reach = np.zeros(m)
        if np.any(on_bnd):
            gb = problem.boundary_values(domain.project(q[on_bnd]))
            rhs += np.bincount(qrow[on_bnd], weights=w[on_bnd] * gb, minlength=m)
        inner = ~on_bnd
        itp = interpolator(q[inner])
        wi, qi = w[inner], qrow[inner]
        cols = itp.indices
        vals = -wi[:, None] * itp.coefficients  # A_im = −w c
        np.maximum.at(reach, qi, itp.reach + np.hypot(*(q[inner] - points[r][qi]).T))
        is_b = boundary[cols]
        rhs -= np.bincount(
            np.broadcast_to(qi[:, None], cols.shape)[is_b],
            weights=(vals * gvals[cols])[is_b],
            minlength=m,
        )
        diag = np.bincount(qrow, weights=w, minlength=m)  # Σ_j w_ij (all nodes, incl. ∂D)
        coo_r = np.concatenate([np.broadcast_to(qi[:, None], cols.shape)[~is_b], np.arange(m)])
        coo_c = np.concatenate([cols[~is_b], r])
        coo_v = np.concatenate([vals[~is_b], diag])
        blk = sp.coo_matrix((coo_v, (coo_r, coo_c)), shape=(m, len(points))).tocsr()
        blk.sum_duplicates()
        blk.sort_indices()
        blocks.append(blk)
        rhs_parts.append(rhs)
        reach_parts.append(np.maximum(reach, hr * rule.rho_max))
    mat = sp.vstack(blocks, format="csr") if blocks else sp.csr_matrix((0, len(points)))
    rhs = np.concatenate(rhs_parts) if rhs_parts else np.zeros(0)
    scale = np.ones(len(rows))
    if row_scaling == "unit":
        scale = h**2 / wq.sum()  # 1 / Σ_j w_ij
        mat = sp.diags(scale) @ mat
        mat.sort_indices()
        rhs = rhs * scale
    return LocalRows(
        rows=rows,
        indptr=mat.indptr.astype(np.int64),
        indices=mat.indices.astype(np.int64),
        data=mat.data,
        rhs=rhs,
        h=h,
        reach=np.concatenate(reach_parts) if reach_parts else np.zeros(0),
        scale=scale,
    )
