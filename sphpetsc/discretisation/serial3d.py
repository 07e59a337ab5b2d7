"""A serial 3D solve (scipy sparse): the pieces of the 3D method assembled and checked.

Row i of Δ_h is the ball rule's kernel-weighted sum (docs/method/kernels3d.md)

    (1/h_i²) Σ_j B_j w(ρ_j) (u(x_i + h_i ξ_j) − u_i),   h_i = min(κ dx, dist(x_i, ∂D)/ρ_max),

with the node values from least-squares fits (:mod:`sphpetsc.fit`):

``fit="particle"`` (the 2D default ``lsq4p``'s ``lsqp``)
    one fit p_i per particle to its k nearest particles (interior and boundary), valued at
    every node. For a rule exact on w·p_i the row *is* Δp_i(x_i) + (W/h_i²)(p_i(x_i) − u_i),
    W the weight sum of the nodes valued by the fit (36 for corrected4 with the centre
    node, 21.6 without). All nodes of a row share one neighbour list, so the row is one
    functional Σ_j w_ij φ(z_ij) and costs one triangular solve.
``fit="node"`` (the 2D ``lsq``)
    one fit per off-centre node to the node's own k nearest.

A node on ∂D (distance ≤ 1e-9 h_i) takes g there. The assembled system is A u = b with
A = −Δ_h on the interior particles (boundary particles carry g: their coefficients move to
b), each row divided by Σ_j |w_j| / h_i² (unit scale, as the 2D stencil does).

Presets (:data:`PRESETS`): ``lsq4p`` (degree-5 fit per particle to 85 neighbours,
corrected4, ball rule of degree 9, 77 nodes, the centre skipped: W = 21.6), ``lsqp``
(cubic per particle to 36, Brookshaw, degree-5 rule, 15 nodes, W = 14) and ``lsq`` (cubic
per node). Neighbour counts and both centre choices: docs/results/three_d/three_d_orders.md.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from typing import Callable

import numpy as np
import scipy.sparse as sp
from scipy.spatial import cKDTree

from sphpetsc.discretisation import kernels3d
from sphpetsc.discretisation.ball_rules import ball_rule
from sphpetsc.fit import monomials
from sphpetsc.fit.least_squares import fit as lsq_fit
from sphpetsc.fit.least_squares import nearest_neighbours

__all__ = ["PRESETS", "Scheme3D", "System3D", "assemble", "relative_error", "solve"]

_ON_BOUNDARY = 1e-9  # relative to h_i: a node this close to ∂D is on ∂D
#: Refits of a fit above the Lebesgue bound (k → ⌈1.5 k⌉ each: 85 → 128 → 192).
LEBESGUE_ROUNDS = 2
#: A row is poor when a_ii ≤ 0 or Σ_{m≠i} |a_im| > this × a_ii (the 2D stencil's rule).
POOR_ROW_RATIO = 10.0
_CHUNK = 1024  # rows per batch (the (rows, K, M) QR temporaries: 1024·101·56·8 B = 46 MB)


@dataclass(frozen=True)
class Scheme3D:
    """The choices of the 3D row.

    Attributes
    ----------
    name : str
    degree, neighbours : int
        The fit's degree and its k nearest particles.
    kernel : str
        One of :data:`sphpetsc.discretisation.kernels3d.KERNELS`.
    rule : int
        The ball rule's degree (5, 9, 13), ≥ the kernel's order + the fit's degree.
    fit : {'particle', 'node'}
    centre : bool
        Value the rule's centre node by the fit (``particle`` only): W = d·M₀. Otherwise
        the centre is skipped, as in 2D.
    kappa : float
        h = κ · dx (``smoothing='global'``) or κ · s_i, the local spacing of
        :mod:`sphpetsc.discretisation.smoothing3d` (``'local'``).
    lebesgue : float
        ``particle`` only: a fit whose Lebesgue constant max_q Σ_m |c_m(q)| at the rule's
        outer nodes exceeds this is refit to ⌈1.5 k⌉ neighbours, up to
        :data:`LEBESGUE_ROUNDS` times (the 2D presets use 20; default off).
    """

    name: str = "lsq4p"
    degree: int = 5
    neighbours: int = 85
    kernel: str = "corrected4"
    rule: int = 9
    fit: str = "particle"
    centre: bool = False
    kappa: float = 2.0
    boundary: str = "shrink"
    smoothing: str = "global"
    lebesgue: float = float("inf")

    def __post_init__(self):
        if self.smoothing not in ("global", "local"):
            raise ValueError(f"smoothing must be 'global' or 'local', got {self.smoothing!r}")
        if not self.lebesgue > 1:
            raise ValueError(f"lebesgue must be a number > 1, got {self.lebesgue!r}")
        if self.boundary not in ("shrink", "none"):
            raise ValueError(f"boundary must be 'shrink' or 'none', got {self.boundary!r}")
        if self.boundary == "none" and self.fit != "particle":
            raise ValueError("boundary 'none' puts nodes outside D: only fit='particle' "
                             "values them")
        if self.fit not in ("particle", "node"):
            raise ValueError(f"fit must be 'particle' or 'node', got {self.fit!r}")
        if self.kernel not in kernels3d.KERNELS:
            raise ValueError(f"kernel must be one of {list(kernels3d.KERNELS)}, got "
                             f"{self.kernel!r}")
        need = kernels3d.kernel_order(self.kernel) + self.degree
        if self.rule < need:
            raise ValueError(f"a degree-{self.rule} rule does not integrate the row of kernel "
                             f"{self.kernel} times a degree-{self.degree} fit (needs ≥ {need})")
        nm = monomials.n_monomials(self.degree, 3)
        if self.neighbours < nm:
            raise ValueError(f"neighbours must be ≥ {nm} for a degree-{self.degree} fit in 3D")


#: The 3D presets. ``lsq4p``: k = 85 and the centre node skipped (W = 21.6) measured 1.3–3×
#: more accurate than the prototype's k = 101 with W = 36 on the cube, ball, shell and an
#: STL torus, with fewer nonzeros per row and GMRES + AMG iterations
#: (docs/results/three_d/three_d_orders.md).
PRESETS = {
    "lsq4p": Scheme3D("lsq4p", 5, 85, "corrected4", 9, "particle", False),
    "lsqp": Scheme3D("lsqp", 3, 36, "brookshaw", 5, "particle", True),
    "lsq": Scheme3D("lsq", 3, 36, "brookshaw", 5, "node", False),
}


@dataclass
class System3D:
    """The assembled interior system A u = b, with what the measurements need.

    Attributes
    ----------
    matrix : scipy.sparse.csr_matrix (m, m)
        A = −Δ_h on the interior particles, rows unit-scaled.
    rhs : ndarray (m,)
    interior : ndarray (m,)
        Indices of the interior particles (the unknowns' order).
    h : ndarray (m,)
    widened : int
        Fits that were redone with more neighbours (rank-deficient V, or above the
        Lebesgue bound).
    seconds : dict
        Time per stage (``search``, ``fit``, ``assemble``).
    """

    matrix: sp.csr_matrix
    rhs: np.ndarray
    interior: np.ndarray
    h: np.ndarray
    widened: int = 0
    seconds: dict = field(default_factory=dict)

    @property
    def nnz_per_row(self) -> np.ndarray:
        return np.diff(self.matrix.indptr)

    def row_quality(self) -> tuple[np.ndarray, np.ndarray]:
        """The diagonal a_ii and the off-diagonal ratio Σ_{m≠i} |a_im| / a_ii (inf where
        a_ii ≤ 0) of every row; poor rows: :data:`POOR_ROW_RATIO`."""
        a = self.matrix
        diag = a.diagonal()
        off = np.asarray(abs(a).sum(axis=1)).ravel() - np.abs(diag)
        with np.errstate(divide="ignore", invalid="ignore"):
            return diag, np.where(diag > 0, off / diag, np.inf)


def _fit_rows(points, tree, centres, k, degree, ids):
    """QR fits of ``degree`` around ``centres`` to their k nearest particles (ties by id);
    the caller widens the ones that are not ``determined``."""
    idx, _ = nearest_neighbours(points, centres, k, ids, tree=tree)
    return lsq_fit(points, centres, idx, degree)


def assemble(points: np.ndarray, boundary: np.ndarray, domain, f: Callable, g: Callable,
             scheme: Scheme3D | str = "lsq4p", spacing: float | None = None,
             ids: np.ndarray | None = None) -> System3D:
    """Assemble A = −Δ_h (rows unit-scaled) and b for the interior particles.

    Parameters
    ----------
    points : ndarray (n, 3)
    boundary : ndarray of bool (n,)
        True for particles on ∂D (known values g).
    domain
        A 3D domain: ``distance`` (positive inside) and ``project``.
    f, g : callable
        Δu = f in D, u = g on ∂D; each takes an (m, 3) array.
    scheme : Scheme3D or str
        A :data:`PRESETS` name or a scheme.
    spacing : float, optional
        dx (default (|D|/N)^{1/3}, N the interior count).
    ids : ndarray, optional
        Global ids for the tie rule (default the positions).

    Returns
    -------
    System3D
    """
    scheme = PRESETS[scheme] if isinstance(scheme, str) else scheme
    points = np.ascontiguousarray(points, dtype=float)
    boundary = np.asarray(boundary, dtype=bool)
    ids = np.arange(len(points)) if ids is None else np.asarray(ids)
    interior = np.flatnonzero(~boundary)
    m = len(interior)
    if spacing is None:
        spacing = float((domain.volume / m) ** (1.0 / 3.0))
    col = np.full(len(points) + 1, -1, dtype=np.int64)
    col[interior] = np.arange(m)
    gval = np.zeros(len(points))
    gval[boundary] = g(points[boundary])
    rule = ball_rule(scheme.rule)
    wj = kernels3d.node_weights(scheme.kernel, rule.weights, rule.radii)
    centre = rule.radii == 0.0
    use = ~centre if (scheme.fit == "node" or not scheme.centre) else np.ones(rule.n, bool)
    xi, wj = rule.points[use], wj[use]
    xint = points[interior]
    dist = domain.distance(xint)
    if np.any(dist <= 0):
        raise ValueError("assemble: an interior particle lies on or outside ∂D")
    if scheme.smoothing == "local":
        from sphpetsc.discretisation.smoothing3d import local_spacing3d

        h = scheme.kappa * local_spacing3d(points, xint, dist)
    else:
        h = np.full(m, scheme.kappa * spacing)
    if scheme.boundary == "shrink":
        h = np.minimum(h, dist / rule.rho_max)
    t0 = time.perf_counter()
    tree = cKDTree(points)
    seconds = {"search": 0.0, "fit": 0.0, "assemble": 0.0}
    seconds["search"] += time.perf_counter() - t0
    rows_r, rows_c, rows_v = [], [], []
    rhs = -f(xint)
    diag = np.zeros(m)
    widened = 0
    scale = h**2 / np.abs(wj).sum()
    for lo in range(0, m, _CHUNK):
        hi = min(m, lo + _CHUNK)
        x, hr = xint[lo:hi], h[lo:hi]
        q = x[:, None, :] + hr[:, None, None] * xi[None]  # (r, P, 3)
        w = wj[None, :] / hr[:, None] ** 2  # (r, P)
        dq = domain.distance(q.reshape(-1, 3)).reshape(q.shape[:2])
        if scheme.boundary == "none":  # nodes outside D are the fit's, like any other
            dq = np.abs(dq)
        on = dq <= _ON_BOUNDARY * hr[:, None]
        if on.any():  # a node on ∂D takes g there (its term w (g − u_i))
            gq = np.zeros(on.shape)
            gq[on] = g(domain.project(q[on]))
            rhs[lo:hi] += (w * gq).sum(axis=1)
        diag[lo:hi] += w.sum(axis=1)
        wf = np.where(on, 0.0, w)  # the fit's nodes
        r_local = np.arange(lo, hi)
        if scheme.fit == "particle":
            t1 = time.perf_counter()
            k = scheme.neighbours
            todo = np.arange(hi - lo)
            rounds = 0
            outer = rule.radii[use] == rule.radii.max()
            while len(todo):
                fits = _fit_rows(points, tree, x[todo], k, scheme.degree, ids)
                ok = fits.determined
                if np.isfinite(scheme.lebesgue) and rounds < LEBESGUE_ROUNDS and ok.any():
                    good = np.flatnonzero(ok)
                    _, cv = _subset(fits, ok).value(q[todo[good]][:, outer])
                    ok[good[np.abs(cv).sum(axis=2).max(axis=1) > scheme.lebesgue]] = False
                rounds += 1
                if not ok.all():
                    widened += int((~ok).sum())
                sel = todo[ok]
                if len(sel):
                    sub = _subset(fits, ok)
                    idx, c = sub.weighted_values(q[sel], wf[sel])
                    _emit(rows_r, rows_c, rows_v, r_local[sel], idx, c)
                todo = todo[~ok]
                k = min(len(points), -(-3 * k // 2))
                if len(todo) and k == len(points):
                    raise ValueError("assemble: a fit is not determined by all particles")
            seconds["fit"] += time.perf_counter() - t1
        else:
            t1 = time.perf_counter()
            nodes = q.reshape(-1, 3)
            wflat = wf.reshape(-1)
            live = np.flatnonzero(wflat != 0.0)
            rr = np.repeat(r_local, q.shape[1])[live]
            k = scheme.neighbours
            todo = np.arange(len(live))
            while len(todo):
                fits = _fit_rows(points, tree, nodes[live[todo]], k, scheme.degree, ids)
                ok = fits.determined
                widened += int((~ok).sum())
                sel = todo[ok]
                if len(sel):
                    sub = _subset(fits, ok)
                    idx, c = sub.value(nodes[live[sel]])
                    _emit(rows_r, rows_c, rows_v, rr[sel], idx, c * wflat[live[sel], None])
                todo = todo[~ok]
                k = min(len(points), -(-3 * k // 2))
                if len(todo) and k == len(points):
                    raise ValueError("assemble: a fit is not determined by all particles")
            seconds["fit"] += time.perf_counter() - t1
    t2 = time.perf_counter()
    r = np.concatenate(rows_r)
    c = np.concatenate(rows_c)
    v = np.concatenate(rows_v)
    # Δ_h row: Σ c u_m − diag u_i (+ known parts); A = −Δ_h
    known = col[c] < 0
    np.add.at(rhs, r[known], -(-v[known] * gval[c[known]]))
    r_in, c_in, v_in = r[~known], col[c[~known]], -v[~known]
    r_all = np.concatenate([r_in, np.arange(m)])
    c_all = np.concatenate([c_in, np.arange(m)])
    v_all = np.concatenate([v_in, diag])
    a = sp.coo_matrix((v_all * scale[r_all], (r_all, c_all)), shape=(m, m)).tocsr()
    a.sum_duplicates()
    a.eliminate_zeros()
    seconds["assemble"] += time.perf_counter() - t2
    return System3D(a, rhs * scale, interior, h, widened, seconds)


def _subset(fits, ok):
    return replace(fits, indices=fits.indices[ok], centres=fits.centres[ok],
                   scale=fits.scale[ok], q=fits.q[ok], r=fits.r[ok], rank=fits.rank[ok])


def _emit(rr, cc, vv, rows, idx, coef):
    rr.append(np.repeat(rows, idx.shape[1]))
    cc.append(idx.reshape(-1))
    vv.append(coef.reshape(-1))


def solve(system: System3D, method: str = "lu", rtol: float = 1e-12
          ) -> tuple[np.ndarray, dict]:
    """Solve A u = b by sparse LU (``lu``, SuperLU) or GMRES preconditioned by pyamg's
    smoothed aggregation (``amg``). Returns (u on the interior, info)."""
    a, b = system.matrix, system.rhs
    t0 = time.perf_counter()
    if method == "lu":
        from scipy.sparse.linalg import splu

        lu = splu(a.tocsc())
        u = lu.solve(b)
        info = {"seconds": time.perf_counter() - t0,
                "fill": float(lu.L.nnz + lu.U.nnz) / a.nnz}
        return u, info
    if method == "amg":
        import pyamg

        ml = pyamg.smoothed_aggregation_solver(a, symmetry="nonsymmetric")
        res: list[float] = []
        u = ml.solve(b, tol=rtol, accel="gmres", residuals=res, maxiter=300)
        return u, {"seconds": time.perf_counter() - t0, "iterations": len(res) - 1,
                   "relative_residual": float(np.linalg.norm(b - a @ u) / np.linalg.norm(b))}
    raise ValueError(f"solve: method must be 'lu' or 'amg', got {method!r}")


def relative_error(u: np.ndarray, exact: np.ndarray) -> float:
    """δ = max |u − u_exact| / max |u_exact| (METHOD.md)."""
    return float(np.abs(u - exact).max() / np.abs(exact).max())
