"""Baselines in three dimensions (serial, scipy): the 7-point Laplacian on a grid (FD7)
and P1 finite elements on a Delaunay tetrahedralisation of the particles (P1).

``fd7``
    The grid of step h_a = (b_a − a_a)/n_a over the domain's bounding box; the unknowns
    are the grid nodes strictly inside D. Where a node's neighbour along an axis is not
    inside, the arm is cut at the boundary (found by bisection of the signed distance
    along the axis, to 1e-14 of h) and the second difference is Shortley–Weller's,
    2/(h⁻ + h⁺) ((u⁺ − u_i)/h⁺ − (u_i − u⁻)/h⁻), with g at the cut: second order, an
    M-matrix, not symmetric where arms are cut (:func:`solve_baseline` picks GMRES).
    On a box the cuts are the box faces, so it is the plain 7-point stencil.
``p1``
    scipy.spatial.Delaunay of all particles; tetrahedra whose centroid is not inside D
    (a non-convex D: shell, difference, mesh) and flat ones (volume ≤ 1e-12 × the mean:
    four coplanar particles on a face of a box) are dropped; the stiffness matrix
    K_ij = Σ_T |T| ∇φ_i·∇φ_j and the consistent mass matrix give K u = −M f on the
    interior particles, u = g on the boundary ones. Slivers (near-flat tetrahedra with
    spread vertices) stay: the stiffness matrix is symmetric positive definite whatever
    the shapes, and :attr:`Baseline3D.quality` reports the worst one (the radius ratio
    3 r_in / r_out, 1 for a regular tetrahedron). On a non-convex D the kept mesh is not
    bounded by boundary particles alone, nor is the hull on a ball: an interior particle
    between a face of the boundary particles' polyhedron and the sphere is a hull vertex,
    and a dropped tetrahedron across a hole may have an interior particle as a vertex.
    Such an *exposed* particle (on a free face of the kept mesh) would have a row that
    misses part of its support, a Neumann condition in disguise (measured: u = x + y + z
    missed by 2.5e-2 on the unit ball at 1,500 particles, 22 of them exposed). With
    ``exposed="dirichlet"`` (the default) they are the mesh's boundary nodes and take
    g at their positions, as a fitted mesh's boundary nodes would; ``"keep"`` leaves
    their rows. ``info["exposed"]`` counts them.

Both return the solution on their own nodes and the pieces a cost comparison needs.
:func:`amg_solve` is the serial pyamg solve of these comparisons (the baselines' and the
method's own rows, scipy matrices from :func:`sphpetsc.discretisation.serial.assemble_serial`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import scipy.sparse as sp

__all__ = ["Baseline3D", "amg_solve", "fd7", "p1", "solve_baseline"]


@dataclass
class Baseline3D:
    """A baseline's system and solution.

    Attributes
    ----------
    points : ndarray (m, 3)
        The unknowns' positions.
    matrix : scipy.sparse.csr_matrix (m, m)
    rhs : ndarray (m,)
    u : ndarray (m,) or None
        The solution after :func:`solve_spd`.
    seconds : dict
        Time per stage (``build``: grid or tetrahedralisation, ``assemble``, ``solve``).
    quality : float
        P1: the worst kept tetrahedron's radius ratio; FD7: the smallest cut fraction
        h⁻/h of an arm (nodes within 1e-9 h of ∂D are taken as on it).
    dropped : int
        P1: tetrahedra dropped (outside D or flat).
    """

    points: np.ndarray
    matrix: sp.csr_matrix
    rhs: np.ndarray
    u: np.ndarray | None = None
    seconds: dict = field(default_factory=dict)
    quality: float = 1.0
    dropped: int = 0
    info: dict = field(default_factory=dict)

    @property
    def nnz_per_row(self) -> float:
        return float(self.matrix.nnz / max(1, self.matrix.shape[0]))


def _cut(domain, x: np.ndarray, axis: int, step: float, h: float) -> np.ndarray:
    """The fraction t ∈ (0, 1] of the arm from x (inside) by ``step`` along ``axis`` at
    which it leaves D (bisection of the signed distance)."""
    lo, hi = np.zeros(len(x)), np.ones(len(x))
    e = np.zeros(3)
    e[axis] = step
    for _ in range(int(np.ceil(np.log2(1e14))) + 1):
        mid = 0.5 * (lo + hi)
        inside = domain.distance(x + mid[:, None] * e) > 0
        lo = np.where(inside, mid, lo)
        hi = np.where(inside, hi, mid)
    return hi


def fd7(domain, n: int | tuple[int, int, int], f: Callable, g: Callable) -> Baseline3D:
    """The 7-point Laplacian on an n × n × n grid of the bounding box (module docstring).

    Parameters
    ----------
    domain
        A 3D domain (``bounds``, ``distance``).
    n : int or (nx, ny, nz)
        Intervals per axis.
    f, g : callable
        Δu = f in D, u = g on ∂D; each takes an (m, 3) array.
    """
    t0 = time.perf_counter()
    lo, hi = np.array(domain.bounds[:3], float), np.array(domain.bounds[3:], float)
    ns = np.array([n, n, n] if np.isscalar(n) else n, dtype=np.int64)
    h = (hi - lo) / ns
    axes = [lo[a] + h[a] * np.arange(ns[a] + 1) for a in range(3)]
    axes = [np.where(np.arange(ns[a] + 1) == ns[a], hi[a], axes[a]) for a in range(3)]
    ijk = np.stack(np.meshgrid(*[np.arange(k + 1) for k in ns], indexing="ij"),
                   -1).reshape(-1, 3)
    pts = np.column_stack([axes[a][ijk[:, a]] for a in range(3)])
    # a node within 1e-9 h of ∂D is on it (its arms would be cut to ~1e-15 of h)
    inside = domain.distance(pts) > 1e-9 * float(h.min())
    number = np.full(len(pts), -1, dtype=np.int64)
    number[inside] = np.arange(int(inside.sum()))
    x = pts[inside]
    m = len(x)
    t1 = time.perf_counter()
    shape = ns + 1
    flat = np.ravel_multi_index(ijk[inside].T, shape)
    rows, cols, vals = [np.arange(m)], [np.arange(m)], [np.zeros(m)]
    rhs = -f(x).astype(float)
    diag = np.zeros(m)
    worst = 1.0
    for a in range(3):
        stride = int(np.prod(shape[a + 1:]))
        arms = []
        for sgn in (-1, 1):
            nb = flat + sgn * stride
            at = ijk[inside][:, a] + sgn
            ok = (at >= 0) & (at <= ns[a])
            nb_in = np.zeros(m, dtype=bool)
            nb_in[ok] = inside[nb[ok]]
            frac = np.ones(m)
            cut = np.flatnonzero(~nb_in)
            if len(cut):
                frac[cut] = _cut(domain, x[cut], a, sgn * h[a], h[a])
            arms.append((nb, nb_in, frac))
        (nl, inl, fl), (nr, inr, fr) = arms
        hl, hr = fl * h[a], fr * h[a]
        cl = 2.0 / (hl * (hl + hr))  # Shortley–Weller: −Δ row, arm coefficients
        cr = 2.0 / (hr * (hl + hr))
        diag += cl + cr
        for nb, nb_in, frac, c, sgn in ((nl, inl, fl, cl, -1), (nr, inr, fr, cr, 1)):
            sel = np.flatnonzero(nb_in)
            rows.append(sel)
            cols.append(number[nb[sel]])
            vals.append(-c[sel])
            out = np.flatnonzero(~nb_in)
            if len(out):
                e = np.zeros(3)
                e[a] = sgn * h[a]
                rhs[out] += c[out] * g(x[out] + frac[out, None] * e)
                worst = min(worst, float(frac[out].min()))
    vals[0] = diag
    a_mat = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows),
                                                  np.concatenate(cols))), shape=(m, m))
    t2 = time.perf_counter()
    return Baseline3D(x, a_mat, rhs, seconds={"build": t1 - t0, "assemble": t2 - t1},
                      quality=worst, info={"n": ns.tolist(), "h": h.tolist(),
                                           "symmetric": worst == 1.0})


def _radius_ratio(tet: np.ndarray, vol: np.ndarray) -> np.ndarray:
    """3 r_in / r_out of tetrahedra (nt, 4, 3): 1 regular, 0 flat."""
    faces = [(1, 2, 3), (0, 2, 3), (0, 1, 3), (0, 1, 2)]
    area = sum(0.5 * np.linalg.norm(np.cross(tet[:, j] - tet[:, i], tet[:, k] - tet[:, i]),
                                    axis=1) for i, j, k in faces)
    r_in = 3.0 * vol / area
    a, b, c = (tet[:, k] - tet[:, 0] for k in (1, 2, 3))
    num = (np.einsum("ij,ij->i", a, a)[:, None] * np.cross(b, c)
           + np.einsum("ij,ij->i", b, b)[:, None] * np.cross(c, a)
           + np.einsum("ij,ij->i", c, c)[:, None] * np.cross(a, b))
    r_out = np.linalg.norm(num, axis=1) / (12.0 * vol)
    return 3.0 * r_in / r_out


def p1(points: np.ndarray, boundary: np.ndarray, domain, f: Callable, g: Callable,
       exposed: str = "dirichlet") -> Baseline3D:
    """P1 finite elements on the Delaunay tetrahedralisation of ``points`` (module
    docstring); the unknowns are the particles not flagged ``boundary`` (nor exposed,
    with ``exposed="dirichlet"``).

    Raises
    ------
    ValueError
        An interior particle in no kept tetrahedron (its row would vanish).
    """
    from scipy.spatial import Delaunay

    t0 = time.perf_counter()
    pts = np.ascontiguousarray(points, dtype=float)
    boundary = np.asarray(boundary, dtype=bool)
    tets = Delaunay(pts).simplices
    x = pts[tets]  # (nt, 4, 3)
    e = x[:, 1:] - x[:, :1]
    vol = np.abs(np.linalg.det(e)) / 6.0
    keep = vol > 1e-12 * vol.mean()
    keep &= domain.distance(x.mean(axis=1)) > 0
    dropped = int((~keep).sum())
    tets, x, e, vol = tets[keep], x[keep], e[keep], vol[keep]
    # free faces of the kept mesh (faces of one kept tetrahedron): their interior
    # particles are cut off from part of their support, a Neumann-like row
    fc = np.sort(np.concatenate([tets[:, [1, 2, 3]], tets[:, [0, 2, 3]], tets[:, [0, 1, 3]],
                                 tets[:, [0, 1, 2]]]), axis=1)
    uniq, counts = np.unique(fc, axis=0, return_counts=True)
    on_free = np.unique(uniq[counts == 1])
    is_exposed = np.zeros(len(pts), dtype=bool)
    is_exposed[on_free] = ~boundary[on_free]
    if exposed not in ("dirichlet", "keep"):
        raise ValueError(f"exposed must be 'dirichlet' or 'keep', got {exposed!r}")
    if exposed == "dirichlet":
        boundary = boundary | is_exposed
    t1 = time.perf_counter()
    grads = np.empty((len(tets), 4, 3))
    grads[:, 1:] = np.linalg.inv(e).transpose(0, 2, 1)  # ∇λ_1..3 are the rows of E⁻ᵀ
    grads[:, 0] = -grads[:, 1:].sum(axis=1)
    k_el = vol[:, None, None] * np.einsum("tik,tjk->tij", grads, grads)
    m_el = vol[:, None, None] / 20.0 * (np.ones((4, 4)) + np.eye(4))
    r = np.repeat(tets, 4, axis=1).reshape(-1)
    c = np.tile(tets, (1, 4)).reshape(-1)
    n = len(pts)
    stiff = sp.csr_matrix((k_el.reshape(-1), (r, c)), shape=(n, n))
    mass = sp.csr_matrix((m_el.reshape(-1), (r, c)), shape=(n, n))
    unknown = np.flatnonzero(~boundary)
    known = np.flatnonzero(boundary)
    lonely = unknown[np.diff(stiff.indptr)[unknown] == 0]
    if len(lonely):
        p = pts[lonely[0]]
        raise ValueError(f"P1: {len(lonely)} interior particle(s) lie in no tetrahedron "
                         f"inside D (first: ({p[0]:.6g}, {p[1]:.6g}, {p[2]:.6g}))")
    gk = g(pts[known])
    a_mat = stiff[unknown][:, unknown].tocsr()
    rhs = -(mass[unknown] @ f(pts)) - stiff[unknown][:, known] @ gk
    t2 = time.perf_counter()
    return Baseline3D(pts[unknown], a_mat, rhs, seconds={"build": t1 - t0,
                                                         "assemble": t2 - t1},
                      quality=float(_radius_ratio(x, vol).min()), dropped=dropped,
                      info={"tetrahedra": len(tets),
                            "exposed": int(is_exposed.sum())})


def amg_solve(matrix, rhs: np.ndarray, rtol: float = 1e-10, amg: str = "sa",
              accel: str = "gmres", maxiter: int = 500) -> tuple[np.ndarray, dict]:
    """Solve ``matrix`` u = ``rhs`` by a Krylov method preconditioned by pyamg.

    Parameters
    ----------
    matrix : scipy sparse (m, m)
    rhs : ndarray (m,)
    rtol : float
        The relative residual to reach.
    amg : {'sa', 'rs'}
        Smoothed aggregation (``symmetry='nonsymmetric'``, for the method's rows) or
        classical Ruge–Stüben (the baselines').
    accel : {'gmres', 'cg'}
    maxiter : int

    Returns
    -------
    (ndarray, dict)
        u and ``seconds``, ``iterations``, ``relative_residual``.
    """
    import pyamg

    t0 = time.perf_counter()
    a = matrix.tocsr()
    if amg == "sa":
        ml = pyamg.smoothed_aggregation_solver(a, symmetry="nonsymmetric")
    elif amg == "rs":
        ml = pyamg.ruge_stuben_solver(a)
    else:
        raise ValueError(f"amg must be 'sa' or 'rs', got {amg!r}")
    res: list[float] = []
    u = ml.solve(rhs, tol=rtol, accel=accel, residuals=res, maxiter=maxiter)
    return u, {"seconds": time.perf_counter() - t0, "iterations": len(res) - 1,
               "relative_residual": float(np.linalg.norm(rhs - a @ u)
                                          / np.linalg.norm(rhs))}


def solve_baseline(base: Baseline3D, rtol: float = 1e-10) -> Baseline3D:
    """Solve a baseline's system by pyamg's classical AMG (Ruge–Stüben) as the
    preconditioner of CG where the matrix is symmetric (P1, FD7 without cut arms:
    ``info["symmetric"]``), of GMRES on
    the diagonally scaled rows where it is not (Shortley–Weller's cut arms: their
    coefficients grow as 1/h⁻, so unscaled rows would make rtol meaningless); records
    ``u``, the time and the iterations."""
    t0 = time.perf_counter()
    a = base.matrix.tocsr()
    symmetric = base.info.get("symmetric", True)
    b = base.rhs
    if not symmetric:
        d = 1.0 / a.diagonal()
        a, b = sp.diags(d) @ a, d * b
    base.u, info = amg_solve(a, b, rtol, "rs", "cg" if symmetric else "gmres")
    base.seconds["solve"] = time.perf_counter() - t0
    base.info["iterations"] = info["iterations"]
    base.info["krylov"] = "cg" if symmetric else "gmres"
    base.info["relative_residual"] = info["relative_residual"]
    return base
