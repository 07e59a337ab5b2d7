"""Baseline discretisations of −Δ for comparison with the method: 5-point finite differences
and linear (P1) finite elements.

Both produce rows in exactly the form of :func:`sphpetsc.discretisation.stencil.assemble_rows` — a
:class:`~sphpetsc.discretisation.stencil.LocalRows` with one row per requested interior
particle, columns
indexing the given particle arrays (interior particles only, sorted within each row), the
known boundary values moved into ``rhs``, and ``h`` and ``reach`` per row — so the serial
(scipy) and the parallel (PETSc) solve code handle them unchanged. The system is
A u = b with A = −Δ_h (positive diagonal), b_i = −f(x_i) + boundary terms.

``fd5``
    The 5-point Laplacian on a regular lattice (the ``grid`` layout): for row i with its
    lattice neighbours east, west, north and south at distances h_e, h_w, h_n, h_s,

        A_ii = 2/(h_e h_w) + 2/(h_n h_s),   A_ie = −2/(h_e (h_e + h_w)),  … ,
        b_i  = −f(x_i) + Σ_{neighbours on ∂D} (−A_ik) g_k.

    The distances are the true ones (equal up to round-off on a lattice), so the row
    depends only on x_i and its four neighbours, and is exact for quadratics.
``p1fem``
    Galerkin linear finite elements on the Delaunay triangulation of the given particles:
    Σ_T K_T[i, m] u_m = −∫ f φ_i, with K_T the P1 stiffness of triangle T. Rows are *not*
    divided by a mass: they read K u = −M f (about −Δ_h u times the area around x_i).
    A problem's coefficient k scales each K_T by k at the triangle's centroid: the rows of
    −∇·(k∇u) = −f, exact for a k constant on each triangle (a mesh that follows the jumps
    of a piecewise-constant k: the reference of the k-inclusion study,
    docs/results/boundary_conditions/boundary_conditions.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.spatial import Delaunay, cKDTree

from sphpetsc.discretisation.stencil import LocalRows
from sphpetsc.neighbours.morton import morton_order
from sphpetsc.neighbours.ties import tiebreak_offsets
from sphpetsc.problems.problem import Problem

__all__ = ["BASELINES", "FEM_RHS", "Baseline", "fd5_rows", "p1fem_rows"]

BASELINES = ("fd5", "p1fem")
FEM_RHS = ("consistent", "lumped")

_LATTICE_TOL = 1e-6  # neighbours must sit at the lattice offsets to within this · dx
_FD5_CANDIDATES = 9  # self and the 8 nearest: holds the axis neighbours for aspect ≤ 3
_FLAT = 1e-12  # a triangle with 2·area ≤ this · (longest edge)² is dropped as flat
_REACH_MARGIN = 1e-9  # relative safety margin of ``reach`` against round-off


def _check_rows(boundary: np.ndarray, rows: np.ndarray, who: str) -> None:
    if rows.size and np.any(boundary[rows]):
        raise ValueError(f"{who}: rows must be interior particles")


def _csr(coo_r, coo_c, coo_v, m: int, n: int) -> sp.csr_matrix:
    mat = sp.coo_matrix((coo_v, (coo_r, coo_c)), shape=(m, n)).tocsr()
    mat.sum_duplicates()
    mat.eliminate_zeros()  # e.g. P1 couplings across the hypotenuse of right triangles
    mat.sort_indices()
    return mat


def _inputs(points, boundary, rows, who: str
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray, LocalRows | None]:
    """The row builders' arrays, checked, and the empty rows when there are no rows."""
    points = np.asarray(points, dtype=float)
    boundary = np.asarray(boundary, dtype=bool)
    rows = np.asarray(rows, dtype=np.int64)
    _check_rows(boundary, rows, who)
    empty = None
    if len(rows) == 0:
        empty = _local_rows(rows, sp.csr_matrix((0, len(points))), np.zeros(0), np.zeros(0),
                            np.zeros(0))
    return points, boundary, rows, empty


def _boundary_values(points: np.ndarray, boundary: np.ndarray, problem: Problem
                     ) -> np.ndarray:
    """g at the boundary particles, 0 elsewhere."""
    gvals = np.zeros(len(points))
    gvals[boundary] = problem.boundary_values(points[boundary])
    return gvals


def _local_rows(rows, mat, rhs, h, reach) -> LocalRows:
    return LocalRows(
        rows=rows,
        indptr=mat.indptr.astype(np.int64),
        indices=mat.indices.astype(np.int64),
        data=np.asarray(mat.data, dtype=float),
        rhs=np.asarray(rhs, dtype=float),
        h=np.asarray(h, dtype=float),
        reach=np.asarray(reach, dtype=float),
    )


def fd5_rows(points: np.ndarray, boundary: np.ndarray, ids: np.ndarray, rows: np.ndarray,
             problem: Problem, spacing: float) -> LocalRows:
    """Rows of the 5-point finite-difference −Δ_h for particles on a regular lattice.

    Parameters
    ----------
    points, boundary, ids, rows, problem, spacing
        As for :func:`sphpetsc.discretisation.stencil.assemble_rows`. ``points`` may be a
        subset of the
        particles (a rank's own and its halo); row i needs only its four lattice
        neighbours. ``ids`` and ``spacing`` are not needed (the lattice steps are read off
        the particles) and are accepted for a common signature.

    The lattice steps of row i are dx_i (dy_i): the smallest |Δx| (|Δy|) among the 8
    nearest particles that lie on the same horizontal (vertical) line as x_i. Its four
    neighbours must then be particles at x_i ± (dx_i, 0) and x_i ± (0, dy_i), to within
    1e-6·dx_i.

    Returns
    -------
    LocalRows
        ``h`` = sqrt(dx_i dy_i) (the ``spacing`` of the grid layout), ``reach`` =
        1.01·max(dx_i, dy_i): a holder of every particle within ``reach`` of x_i computes the
        same row.

    Raises
    ------
    ValueError
        If a row particle does not have all four neighbours at the lattice offsets (the
        particles are not a regular grid, e.g. layouts ``jitter`` or ``halton``).
    """
    del ids, spacing  # the lattice is read off the particles
    points, boundary, rows, empty = _inputs(points, boundary, rows, "fd5_rows")
    if empty is not None:
        return empty
    m, n = len(rows), len(points)
    if n < 5:
        raise ValueError("fd5 needs particles on a regular grid (layout 'grid'); "
                         f"got only {n} particles")
    tree = cKDTree(points)
    p = points[rows]
    kk = min(_FD5_CANDIDATES, n)
    _, idx = tree.query(p, k=kk)
    d = points[idx[:, 1:]] - p[:, None, :]  # (m, kk-1, 2); column 0 is the particle itself
    ax, ay = np.abs(d[..., 0]), np.abs(d[..., 1])
    tol = _LATTICE_TOL
    dx = np.where((ay <= tol * ax) & (ax > 0), ax, np.inf).min(axis=1)
    dy = np.where((ax <= tol * ay) & (ay > 0), ay, np.inf).min(axis=1)
    ok = np.isfinite(dx) & np.isfinite(dy)
    dx_s, dy_s = np.where(ok, dx, 1.0), np.where(ok, dy, 1.0)
    zero = np.zeros(m)
    offsets = [(dx_s, zero), (-dx_s, zero), (zero, dy_s), (zero, -dy_s)]  # E, W, N, S
    targets = np.concatenate([p + np.column_stack(o) for o in offsets])
    dist, nb = tree.query(targets, k=1)
    nb = nb.reshape(4, m)
    dist = dist.reshape(4, m)
    ok &= np.all(dist <= tol * np.minimum(dx_s, dy_s)[None, :], axis=0)
    if not np.all(ok):
        bad = p[np.argmin(ok)]
        raise ValueError(
            "fd5 needs particles on a regular grid (layout 'grid'); the particle at "
            f"({bad[0]:.6g}, {bad[1]:.6g}) lacks a neighbour at the lattice offsets ±dx, ±dy "
            f"({np.count_nonzero(~ok)} of {m} rows); use baseline 'p1fem' for scattered "
            "particles"
        )
    q = points[nb]  # (4, m, 2): true neighbour positions
    he, hw = q[0, :, 0] - p[:, 0], p[:, 0] - q[1, :, 0]
    hn, hs = q[2, :, 1] - p[:, 1], p[:, 1] - q[3, :, 1]
    w = np.stack([2.0 / (he * (he + hw)), 2.0 / (hw * (he + hw)),
                  2.0 / (hn * (hn + hs)), 2.0 / (hs * (hn + hs))])  # (4, m): A_ik = −w
    diag = w.sum(axis=0)
    is_b = boundary[nb]
    gvals = _boundary_values(points, boundary, problem)
    rhs = -problem.rhs(p) + np.sum(np.where(is_b, w * gvals[nb], 0.0), axis=0)
    local = np.broadcast_to(np.arange(m), (4, m))
    coo_r = np.concatenate([local[~is_b], np.arange(m)])
    coo_c = np.concatenate([nb[~is_b], rows])
    coo_v = np.concatenate([-w[~is_b], diag])
    mat = _csr(coo_r, coo_c, coo_v, m, n)
    return _local_rows(rows, mat, rhs, np.sqrt(dx * dy), 1.01 * np.maximum(dx, dy))


def p1fem_rows(points: np.ndarray, boundary: np.ndarray, ids: np.ndarray, rows: np.ndarray,
               problem: Problem, spacing: float, rhs: str = "consistent") -> LocalRows:
    """Rows of linear finite elements on the Delaunay triangulation of the given particles.

    Row i is Σ_{T ∋ x_i} Σ_m K_T[i, m] u_m = −∫ f φ_i, with K_T[a, b] = ∫_T k ∇φ_a·∇φ_b the
    P1 stiffness (k = 1 unless the problem has a k: then k at T's centroid, or the
    harmonic mean of its vertices' values for a k per particle); columns of boundary
    particles move to the right-hand side with g. The rows are not divided by a mass
    (K u = −M f).

    The triangulation is that of :class:`sphpetsc.fit.interpolation.DelaunayInterpolator`:
    of the particles moved by 1e-7·spacing in a direction fixed by each global id, which
    makes it unique on cocircular grids and the same whatever far-away particles are
    present. Stiffness and load use the true positions; triangles of zero area (three
    collinear boundary particles) are dropped.

    The triangulation covers the convex hull. On a non-convex D its triangles across a
    re-entrant corner or a hole join boundary particles only, and touch no row, except
    where a triangle there has an interior vertex. Dropping those (centroid outside D) is
    not better without a boundary-conforming triangulation: it leaves part of D uncovered,
    and on the L shape (smooth u, 24,000 Halton particles) it raised δ from 8.1e-5 to 1.3e-3.

    Parameters
    ----------
    points, boundary, ids, rows, problem, spacing
        As for :func:`sphpetsc.discretisation.stencil.assemble_rows`.
    rhs : {'consistent', 'lumped'}
        How ∫ f φ_i is integrated. ``'consistent'`` (the default) applies the consistent
        mass matrix M_T = |T|/12 (1 + δ_ab) to the nodal values of f, i.e. integrates the P1
        interpolant of f exactly: the textbook Galerkin method, whose error theory
        (O(h²) in L2) readers know, with no quadrature choice of ours in it.
        ``'lumped'`` uses the row sums |T|/3, i.e. f(x_i) times the area of the barycentric
        dual cell. Both are second order; neither wins everywhere (measured at 25,600
        particles, δ3: grid 6.3e-4 consistent vs 4.1e-4 lumped, Halton 7.2e-4 vs 7.5e-4).
        On the grid the stiffness is exactly the 5-point stencil times dx·dy whichever
        diagonal splits each square, but the mass is not: the id tie-break picks the
        diagonals at random, so a node has 4 to 8 triangles and neither mass reduces the
        rows to FD5.

    Returns
    -------
    LocalRows
        ``h`` = sqrt of the mean area of the triangles around x_i (informative);
        ``reach`` = the distance from x_i to its farthest Delaunay neighbour, enlarged by
        1e-9 relative against round-off. A holder S of every particle within ``reach`` of
        x_i has the same triangles around x_i, hence the same row: each triangle T ∋ x_i of
        the full triangulation has its vertices in S and a circumcircle empty of all
        particles, so T is Delaunay in S too (the tie-break makes the triangulation
        unique); these triangles already cover a neighbourhood of x_i, so S has no others
        at x_i.

    Notes
    -----
    The looser bound max_T (|x_i − c_T| + r_T) (circumcentre c_T, circumradius r_T) is also
    sufficient but is not used: a particle very close to ∂D makes a nearly flat triangle
    with two boundary particles whose circumcircle is huge (measured: up to 55·dx at 1,600
    and 780·dx at 25,600 Halton particles, where the neighbour distance is ≤ 2.5·dx).
    """
    if rhs not in FEM_RHS:
        raise ValueError(f"p1fem rhs must be one of {list(FEM_RHS)}, got {rhs!r}")
    points, boundary, rows, empty = _inputs(points, boundary, rows, "p1fem_rows")
    if empty is not None:
        return empty
    ids = np.asarray(ids, dtype=np.int64)
    m, n = len(rows), len(points)
    if n < 3:
        raise ValueError(f"p1fem needs at least 3 particles, got {n}")
    moved = points + 1e-7 * spacing * tiebreak_offsets(ids)
    # qhull inserts points in the order given; a spatial (Morton) order is 1.2–1.5× faster on
    # scattered points, and the triangulation of points in general position is unique
    order = morton_order(moved, bits=8)
    simp = order[Delaunay(moved[order]).simplices.astype(np.int64)]
    pos = np.full(n, -1, dtype=np.int64)
    pos[rows] = np.arange(m)
    simp = simp[np.any(pos[simp] >= 0, axis=1)]  # only triangles that touch a row
    # canonical vertex order (by global id): the same arithmetic on every rank
    simp = np.take_along_axis(simp, np.argsort(ids[simp], axis=1, kind="stable"), axis=1)
    a, b, c = (points[simp[:, k]] for k in range(3))
    det = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    edge2 = np.max([np.sum((b - a) ** 2, 1), np.sum((c - b) ** 2, 1), np.sum((a - c) ** 2, 1)],
                   axis=0)
    keep = np.abs(det) > _FLAT * edge2
    simp, a, b, c, det = simp[keep], a[keep], b[keep], c[keep], det[keep]
    area = 0.5 * np.abs(det)
    # ∇φ_k = (by_k, bx_k) / det with (by_k, bx_k) = (y_{k+1} − y_{k+2}, x_{k+2} − x_{k+1})
    v = np.stack([a, b, c], axis=1)  # (t, 3, 2)
    v1, v2 = np.roll(v, -1, axis=1), np.roll(v, -2, axis=1)
    gy = v1[..., 1] - v2[..., 1]
    gx = v2[..., 0] - v1[..., 0]
    stiff = (gy[:, :, None] * gy[:, None, :] + gx[:, :, None] * gx[:, None, :]) / (
        4.0 * area[:, None, None]
    )  # (t, 3, 3)
    if problem.k is not None:  # ∫_T k ∇φ_a·∇φ_b with k at the centroid
        stiff = stiff * _triangle_k(problem, points, ids, simp)[:, None, None]
    # load −∫ f φ_a = −Σ_b M_ab f_b
    verts = np.unique(simp)
    fv = np.zeros(n)
    fv[verts] = problem.rhs(points[verts])
    fs = fv[simp]  # (t, 3)
    if rhs == "consistent":
        load = area[:, None] / 12.0 * (fs + fs.sum(axis=1, keepdims=True))
    else:
        load = area[:, None] / 3.0 * fs
    gvals = _boundary_values(points, boundary, problem)
    ra = pos[simp]  # (t, 3) row position of each vertex, −1 if not a row
    is_row = ra >= 0
    out_rhs = -np.bincount(ra[is_row], weights=load[is_row], minlength=m)
    # stiffness entries (t, a, b) with vertex a a row
    row_ab = np.broadcast_to(ra[:, :, None], stiff.shape)
    col_ab = np.broadcast_to(simp[:, None, :], stiff.shape)
    sel = row_ab >= 0
    bcol = boundary[col_ab]
    to_rhs = sel & bcol
    out_rhs -= np.bincount(row_ab[to_rhs], weights=(stiff * gvals[col_ab])[to_rhs], minlength=m)
    ent = sel & ~bcol
    mat = _csr(row_ab[ent], col_ab[ent], stiff[ent], m, n)
    # h and reach per row
    ntri = np.bincount(ra[is_row], minlength=m)
    if np.any(ntri == 0):
        bad = points[rows[np.argmin(ntri)]]
        raise ValueError(f"p1fem: particle ({bad[0]:.6g}, {bad[1]:.6g}) is in no triangle")
    h = np.sqrt(np.bincount(ra[is_row], weights=np.broadcast_to(area[:, None], ra.shape)[is_row],
                            minlength=m) / ntri)
    # farthest other vertex of each triangle, seen from each vertex
    dist = np.linalg.norm(v[:, :, None, :] - v[:, None, :, :], axis=3).max(axis=2)  # (t, 3)
    reach = np.zeros(m)
    np.maximum.at(reach, ra[is_row], dist[is_row])
    return _local_rows(rows, mat, out_rhs, h, reach * (1.0 + _REACH_MARGIN))


def _triangle_k(problem: Problem, points: np.ndarray, ids: np.ndarray, simp: np.ndarray
                ) -> np.ndarray:
    """k of each triangle: at its centroid (k a function, an expression or a number), or
    the harmonic mean of its vertices' values (k per particle)."""
    if isinstance(problem.k, np.ndarray):
        kv = problem.k_values(points[simp.ravel()], ids[simp.ravel()]).reshape(simp.shape)
        return 3.0 / (1.0 / kv).sum(axis=1)
    return problem.k_values(points[simp].mean(axis=1))


_NONZEROS_PER_ROW = {"fd5": 5.0, "p1fem": 7.0}
_PLOT_STYLES = {"fd5": ("black", "s"), "p1fem": ("tab:green", "^")}


@dataclass(frozen=True)
class Baseline:
    """A baseline discretisation that :func:`sphpetsc.assemble` accepts like a scheme.

    Attributes
    ----------
    name : {'fd5', 'p1fem'}
    rhs : {'consistent', 'lumped'}
        The P1-FEM load vector (ignored by ``fd5``).

    Examples
    --------
    >>> Baseline("p1fem").as_dict()
    {'name': 'p1fem', 'rhs': 'consistent'}
    """

    name: str = "fd5"
    rhs: str = "consistent"

    def __post_init__(self):
        if self.name not in BASELINES:
            raise ValueError(f"baseline must be one of {list(BASELINES)}, got {self.name!r}")
        if self.rhs not in FEM_RHS:
            raise ValueError(f"rhs must be one of {list(FEM_RHS)}, got {self.rhs!r}")

    def as_dict(self) -> dict:
        return {"name": self.name, "rhs": self.rhs} if self.name == "p1fem" else {"name": "fd5"}

    @property
    def nonzeros_per_row(self) -> float:
        """Nonzeros per row: the 5-point star (``fd5``), or a vertex and its 6 neighbours
        of a regular P1 mesh (``p1fem``)."""
        return _NONZEROS_PER_ROW[self.name]

    def initial_halo_radius(self, spacing: float) -> float:
        """A first halo radius: the rows reach the nearest neighbours only."""
        return 3.0 * spacing

    @property
    def plot_style(self) -> tuple[str, str]:
        """(matplotlib colour, marker) of this baseline in the studies' plots."""
        return _PLOT_STYLES[self.name]

    def local_rows(self, points: np.ndarray, boundary: np.ndarray, ids: np.ndarray,
                   rows: np.ndarray, problem: Problem, spacing: float) -> LocalRows:
        """Rows of −Δ_h for the interior particles ``rows`` (arguments as for
        :func:`sphpetsc.discretisation.stencil.assemble_rows`)."""
        if self.name == "fd5":
            return fd5_rows(points, boundary, ids, rows, problem, spacing)
        return p1fem_rows(points, boundary, ids, rows, problem, spacing, rhs=self.rhs)
