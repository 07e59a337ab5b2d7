"""Rows for Neumann and Robin boundaries: the condition is data of the fits near it.

The problem is −∇·(k∇u) + c u = −f with, on each tagged part of ∂D, u = g (Dirichlet),
k ∂u/∂n = g_N (Neumann) or k ∂u/∂n + α u = g_R (Robin, α > 0). Neumann and Robin particles
are *flux* particles: unknowns whose data is g_N or g_R.

The design (measured in docs/results/boundary_conditions/boundary_conditions.md):

- **Interior rows near a flux part** keep their form (the kernel-weighted sum over the
  quadrature nodes of the fitted values, or the fit's Laplacian plus its residual term),
  but their fits take each flux neighbour's *condition* as its datum
  (:func:`sphpetsc.fit.constrained.conditioned_fit`) instead of its value: the flux values
  leave the interior rows, g moves to the right-hand side. Quadrature nodes on a flux part
  of ∂D are the fit's values there, like any inner node (only nodes on a Dirichlet part
  take g).
- **A flux particle's row** is u_b − P̃_b(x_b) = (its g-part), P̃_b the fit of b's
  neighbours in which b itself and every other flux neighbour enter by their condition:
  unit diagonal, no flux column but its own. The matrix is block triangular,
  [A_II 0; A_bI I], so the iterative solve sees the interior block alone, whose rows are
  like Dirichlet's; the value u_b is the condition applied to its fit.
- **Corners** take the corner rule of
  :meth:`sphpetsc.problems.problem.Problem.particle_conditions`: Dirichlet wins over a
  flux side; between two flux sides the particle keeps its own side's condition with its
  bisector normal (for exact data, k ∇u·n there).

Why not the row of the issue's prototype (the normal derivative of b's fit = g_N, with the
flux values as columns of the interior rows): GMRES + BoomerAMG broke down on it, and its
"constrained value" variant converged in iterations that grow with the number of flux
particles, with an eigenvalue of negative real part localised along the flux side.

Everything here is numpy on (n, d) points; a row block is returned as dense (Q, W)
columns and values (column −1: none), with the known values already moved to the
right-hand side.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from sphpetsc.fit.constrained import ConditionedFits, conditioned_fit
from sphpetsc.fit.least_squares import nearest_neighbours

__all__ = ["FluxData", "RowBlock", "flux_rows", "gradients", "interior_rows",
           "rows_touching"]
_GRADIENT_CHUNK = 1024  # centres per batch of the gradient fits: ~0.3 GB for 3D quintics


@dataclass(frozen=True)
class FluxData:
    """What the fits need to know about each particle's condition.

    Attributes
    ----------
    flux : ndarray of bool (n,)
        Neumann and Robin particles (unknowns whose datum is their condition).
    known : ndarray of bool (n,)
        Dirichlet particles (known values).
    data : ndarray (n,)
        g at Dirichlet, g_N or g_R at flux particles (NaN elsewhere).
    normals : ndarray (n, d)
        Outward unit normals (read at flux particles).
    alpha : ndarray (n,)
        Robin α (0 at Neumann particles).
    k : ndarray (n,)
        The coefficient k at every particle.
    """

    flux: np.ndarray
    known: np.ndarray
    data: np.ndarray
    normals: np.ndarray
    alpha: np.ndarray
    k: np.ndarray

    @classmethod
    def from_conditions(cls, kind: np.ndarray, data: np.ndarray, alpha: np.ndarray,
                        normals: np.ndarray, k: np.ndarray | None = None) -> FluxData:
        """From :class:`~sphpetsc.problems.problem.ParticleConditions`' arrays (kind −1
        interior, 0 Dirichlet, 1 Neumann, 2 Robin)."""
        kind = np.asarray(kind)
        n = len(kind)
        kv = np.ones(n) if k is None else np.broadcast_to(np.asarray(k, float), (n,)).copy()
        return cls(kind >= 1, kind == 0, np.asarray(data, float), np.asarray(normals, float),
                   np.asarray(alpha, float), kv)

    def fit(self, points: np.ndarray, centres: np.ndarray, indices: np.ndarray,
            degree: int) -> ConditionedFits:
        """The conditioned fits of ``centres`` to ``indices`` (flux neighbours by their
        condition)."""
        return conditioned_fit(points, centres, indices, degree, self.flux, self.normals,
                               self.alpha, self.k)


@dataclass
class RowBlock:
    """Rows of the system, dense per row.

    Attributes
    ----------
    rows : ndarray (Q,)
        The particles whose rows these are.
    cols : ndarray (Q, W)
        Unknown columns (particle indices; −1 unused).
    vals : ndarray (Q, W)
    rhs : ndarray (Q,)
        With the known values and the flux data moved in.
    reach : ndarray (Q,) or None
        The distance from each row's particle to the farthest particle its fits used
        (a halo of that radius gives the same row on any number of ranks).
    """

    rows: np.ndarray
    cols: np.ndarray
    vals: np.ndarray
    rhs: np.ndarray
    reach: np.ndarray | None = None

    def diagonal(self) -> np.ndarray:
        """Each row's entry at its own particle (summed)."""
        return np.where(self.cols == self.rows[:, None], self.vals, 0.0).sum(axis=1)

    def absolute_sums(self) -> np.ndarray:
        """Σ_m |a_im| per row."""
        return np.abs(np.where(self.cols >= 0, self.vals, 0.0)).sum(axis=1)


def _to_g(cf: ConditionedFits) -> np.ndarray:
    """Per datum, the factor from a fit's coefficient to the coefficient of the value
    (1) or of the flux data g (s/k)."""
    return np.where(cf.flux, cf.data_scale, 1.0)


def _reach(points: np.ndarray, centres: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """max_m |x_m − c_q| over each centre's neighbours ``idx`` (Q, K)."""
    return np.sqrt(((points[idx] - centres[:, None, :]) ** 2).sum(axis=2)).max(axis=1)


def _to_block(rows, idx, coef, fd: FluxData, rhs, diag=None) -> RowBlock:
    """Columns ``idx`` (Q, W) with values ``coef`` (Q, W) on *data* (value or flux
    datum): known values and flux data to ``rhs``, an optional ``diag`` (Q,) on the
    row's own particle appended."""
    data = np.nan_to_num(fd.data[idx])
    moved = fd.known[idx] | fd.flux[idx]
    rhs = rhs - np.where(moved, coef * data, 0.0).sum(axis=1)
    cols = np.where(moved, -1, idx)
    vals = np.where(moved, 0.0, coef)
    if diag is not None:
        cols = np.column_stack([cols, rows])
        vals = np.column_stack([vals, diag])
    return RowBlock(np.asarray(rows), cols, vals, rhs)


def flux_rows(points: np.ndarray, ids: np.ndarray, fd: FluxData, degree: int,
              neighbours: int, at: np.ndarray | None = None) -> RowBlock:
    """The row u_b − P̃_b(x_b) = g-part of every flux particle b (module docstring).

    P̃_b is fitted to b's ``neighbours`` nearest other particles plus b's own condition
    (b is its own nearest: it enters as a flux datum, never as a value); Dirichlet values
    and all flux data go to the right-hand side. The row's diagonal is 1 and it has no
    other flux column.

    Parameters
    ----------
    points : ndarray (n, d)
    ids : ndarray (n,)
        Global ids (ties in the neighbour search).
    fd : FluxData
    degree, neighbours : int
        The fit's degree and value neighbour count (the scheme's).
    at : ndarray of int, optional
        Only the flux particles among these (a rank's own; default every one).

    Returns
    -------
    RowBlock
    """
    fb = np.flatnonzero(fd.flux)
    if at is not None:
        fb = np.intersect1d(fb, np.asarray(at, dtype=np.int64))
    if not len(fb):
        return RowBlock(fb, np.zeros((0, 1), dtype=np.int64), np.zeros((0, 1)), np.zeros(0),
                        np.zeros(0))
    idx, _ = nearest_neighbours(points, points[fb], neighbours + 1, ids=ids)
    if not np.all(idx[:, 0] == fb):
        raise ValueError("flux_rows: two particles share a position")
    cf = fd.fit(points, points[fb], idx, degree)
    _, c = cf.fits.value(points[fb])
    c = c * _to_g(cf)
    # the row u_b − Σ c_m d_m = 0 on data d: values are columns, data moves across
    block = _to_block(fb, idx, -c, fd, np.zeros(len(fb)), diag=np.ones(len(fb)))
    block.reach = _reach(points, points[fb], idx)
    return block


def interior_rows(points: np.ndarray, ids: np.ndarray, rows: np.ndarray, h: np.ndarray,
                  fd: FluxData, f: np.ndarray, nodes: np.ndarray, weights: np.ndarray,
                  degree: int, neighbours: int, per_particle: bool = True,
                  k_gradient: np.ndarray | None = None, c: np.ndarray | None = None,
                  k_means: np.ndarray | None = None) -> RowBlock:
    """Rows of −∇·(k∇u) + c u = −f for the interior particles ``rows``, from fits whose
    flux neighbours enter by their condition (module docstring), unit-scaled as the
    stencil's rows are (divided by k_i Σ_j |w_j| / h_i²).

    The quadrature sum is the stencil's: Δu(x_i) ≈ Σ_j w_j/h_i² (P(x_i + h_i ξ_j) − u_i),
    every node interpolated by the fit (so nodes on a flux part of ∂D are too). With one
    fit per particle (``per_particle``) that is P_i's Laplacian plus the residual term,
    and ∇·(k∇u) = k ΔP_i + ∇k·∇P_i; with one fit per node (``lsq``), k must be constant.

    Parameters
    ----------
    points, ids : ndarray
    rows : ndarray (m,)
        Interior particles.
    h : ndarray (m,)
        Their smoothing lengths (the stencil's ``LocalRows.h``).
    fd : FluxData
    f : ndarray (m,)
        f at the rows' particles.
    nodes, weights : ndarray (P, d), (P,)
        The rule's off-centre nodes ξ_j and their kernel weights B_j w(ρ_j).
    degree, neighbours : int
    per_particle : bool
        One fit per particle (``lsqp``) or per node (``lsq``).
    k_gradient : ndarray (m, d), optional
        ∇k at the rows' particles (default 0).
    c : ndarray (m,), optional
        The coefficient c ≥ 0 at the rows' particles (default 0).
    k_means : ndarray (m, P), optional
        A mean k̄_ij of k between x_i and each quadrature node x_ij = x_i + h_i ξ_j: the
        *flux* form Σ_j w_j k̄_ij (P(x_ij) − u_i)/h_i² in place of k ΔP + ∇k·∇P
        (``k_gradient`` is then unused). Its truncation error is second order for a smooth
        k when k̄_ij = k_i + ½ ∇k·(x_ij − x_i) + O(h²) (the rule's second moments give
        ∇k·∇u); measured on a smooth k, lsq4p keeps its order 5 and the per-node lsq
        falls to 0.6 (the results page). It takes a k that jumps; per node too.

    Returns
    -------
    RowBlock
    """
    rows = np.asarray(rows, dtype=np.int64)
    m = len(rows)
    if m == 0:
        return RowBlock(rows, np.zeros((0, 1), dtype=np.int64), np.zeros((0, 1)),
                        np.zeros(0), np.zeros(0))
    x = points[rows]
    kv = fd.k[rows]
    if k_means is not None:
        k_gradient = None
    if not per_particle and k_means is None and (k_gradient is not None
                                                 and np.any(k_gradient != 0)):
        raise ValueError("a variable k needs one fit per particle (scheme lsq4p, lsq6p); "
                         "the per-node schemes take a constant k")
    q = x[:, None, :] + h[:, None, None] * nodes[None, :, :]  # (m, P, d)
    w = weights[None, :] / h[:, None] ** 2
    # w_j k̄_ij / k_i (the product form: w_j)
    kw = w if k_means is None else np.asarray(k_means, dtype=float) / kv[:, None] * w
    wsum = kw.sum(axis=1)
    if per_particle:
        idx, _ = nearest_neighbours(points, x, neighbours, ids=ids)
        cf = fd.fit(points, x, idx, degree)
        _, coef = cf.fits.weighted_values(q, kw)  # Σ_j w_j (k̄_ij/k_i) P(x_ij)
        coef = kv[:, None] * coef
        if k_gradient is not None:
            _, grad = cf.fits.gradient()  # (m, d, K)
            coef = coef + np.einsum("md,mdk->mk", k_gradient, grad)
        coef = coef * _to_g(cf)
    else:
        nq = nodes.shape[0]
        flat = q.reshape(-1, q.shape[2])
        nidx, _ = nearest_neighbours(points, flat, neighbours, ids=ids)
        cf = fd.fit(points, flat, nidx, degree)
        _, cv = cf.fits.value(flat)  # (m P, K)
        cv = cv * _to_g(cf)
        idx = nidx.reshape(m, nq * neighbours)
        coef = (cv.reshape(m, nq, neighbours) * kw[:, :, None]).reshape(m, -1)
        coef = kv[:, None] * coef
    diag = kv * wsum + (0.0 if c is None else c)
    scale = h**2 / (kv * np.abs(weights).sum())
    # −(Σ_j w_j P(x_ij) − u_i Σ_j w_j)·k … + c u_i = −f, then × scale
    block = _to_block(rows, idx, -coef * scale[:, None], fd, -f * scale, diag=diag * scale)
    block.reach = _reach(points, x, idx)
    return block


def rows_touching(indptr: np.ndarray, indices: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Positions of the CSR rows with a column in ``mask`` (the stencil's rows that a
    flux particle enters and that :func:`interior_rows` must replace)."""
    counts = np.diff(indptr)
    hit = mask[indices[: indptr[-1]]].astype(np.int64)
    owner = np.repeat(np.arange(len(counts)), counts)
    return np.flatnonzero(np.bincount(owner, weights=hit, minlength=len(counts)) > 0)


def gradients(points: np.ndarray, ids: np.ndarray, u: np.ndarray, fd: FluxData,
              degree: int, neighbours: int, at: np.ndarray | None = None) -> np.ndarray:
    """∇u at the particles ``at`` (default every one) from a fit of the solution.

    Interior and Dirichlet particles: the fit of their ``neighbours`` nearest (themselves
    included) with flux neighbours by their condition; flux particles: the fit of their
    row (:func:`flux_rows`, their own condition included), so ∇u·n there honours it.

    Parameters
    ----------
    u : ndarray (n,)
        The solution at every particle (known values included).

    Returns
    -------
    ndarray (len(at), d)
    """
    at = np.arange(len(points)) if at is None else np.asarray(at, dtype=np.int64)
    own_flux = fd.flux[at]
    out = np.empty((len(at), points.shape[1]))
    d = np.where(fd.flux, np.nan_to_num(fd.data), u)
    tree = None
    for sel, extra in ((np.flatnonzero(~own_flux), 0), (np.flatnonzero(own_flux), 1)):
        if not len(sel):
            continue
        # in chunks: a fit's QR factor is (Q, K, M), 1.9 GB for 50,000 quintics in 3D
        tree = cKDTree(points) if tree is None else tree
        for lo in range(0, len(sel), _GRADIENT_CHUNK):
            part = sel[lo:lo + _GRADIENT_CHUNK]
            c = points[at[part]]
            idx, _ = nearest_neighbours(points, c, neighbours + extra, ids=ids, tree=tree)
            cf = fd.fit(points, c, idx, degree)
            _, g = cf.fits.gradient()  # (Q, d, K) on data
            out[part] = np.einsum("qdk,qk->qd", g, _to_g(cf) * d[idx])
    return out
