"""Values at quadrature points as combinations of particle values (METHOD.md eqs. 15–18).

Every rule answers the same question — *quadrature point q is Σ_m c_m u_m over these
particles m* — in one shape: for Q query points, ``indices (Q, M)`` into the source
particles and ``coefficients (Q, M)`` (M = 3 for the linear rules, k for least squares).
Each rule also reports ``reach (Q,)``: the radius around q within which every particle
was considered. A caller that holds all particles within ``reach`` of q gets the same
answer as one holding every particle; the parallel layer uses this to size its halo.

Ties (equidistant particles, cocircular Delaunay vertices, both common on a grid) are
broken by global particle id, never by storage order, so the answer does not depend on
how particles are distributed over ranks.

Rules
-----
``nearest3``
    The paper's rule: the three particles nearest to q, barycentric (linear Lagrange)
    coefficients of eqs. (16)–(18). If the three are collinear (zero-area triangle), the
    third is replaced by the next-nearest particle that is not collinear with the first two
    (among the 8 nearest); if all 8 are collinear a ``ValueError`` is raised. The point
    need not lie in the triangle: then the rule extrapolates (coefficients < 0).
``delaunay``
    The triangle of the Delaunay triangulation of all particles that contains q.
``lsq``
    A least-squares polynomial of total degree 2 or 3 fitted to the k nearest particles,
    evaluated at q (normal equations on monomials centred at q and scaled by the distance
    of the k-th neighbour).
"""

from __future__ import annotations

import time
from typing import NamedTuple

import numpy as np
from scipy.spatial import Delaunay, cKDTree

__all__ = [
    "INTERPOLATIONS",
    "DelaunayInterpolator",
    "Interpolation",
    "LeastSquaresInterpolator",
    "Nearest3Interpolator",
    "barycentric",
    "make_interpolator",
    "n_monomials",
]

INTERPOLATIONS = ("nearest3", "delaunay", "lsq")
_EXTRA = 8  # extra candidates so that a tie at the k-th distance is resolved by id
_CHUNK = 1 << 15  # queries per vectorised batch (bounds temporary memory)


class Interpolation(NamedTuple):
    """Interpolation of Q query points from source particles."""

    indices: np.ndarray  #: (Q, M) int64 indices into the source particles
    coefficients: np.ndarray  #: (Q, M) float64, each row sums to 1
    reach: np.ndarray  #: (Q,) radius around each query that the answer depends on


def n_monomials(degree: int) -> int:
    """Number of monomials of total degree ≤ ``degree`` in two variables."""
    return (degree + 1) * (degree + 2) // 2


def barycentric(tri: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Barycentric coordinates of points q (Q, 2) in triangles tri (Q, 3, 2).

    Returns the coordinates (Q, 3) and twice the signed area (Q,) (zero: degenerate).
    """
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    v0, v1, vq = b - a, c - a, q - a
    det = v0[:, 0] * v1[:, 1] - v0[:, 1] * v1[:, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        lb = (vq[:, 0] * v1[:, 1] - vq[:, 1] * v1[:, 0]) / det
        lc = (v0[:, 0] * vq[:, 1] - v0[:, 1] * vq[:, 0]) / det
    return np.column_stack([1.0 - lb - lc, lb, lc]), det


def _sorted_neighbours(tree: cKDTree, ids: np.ndarray, q: np.ndarray, k: int, workers: int,
                       owner=None):
    """The k nearest source particles of each query, ties broken by global id.

    Returns (indices (Q, k), squared distances (Q, k), reach (Q,)). The time spent is added
    to ``owner.search_seconds`` (the neighbour-search share of a stencil).
    """
    t0 = time.perf_counter()
    kk = min(k + _EXTRA, tree.n)
    dist, idx = tree.query(q, k=kk, workers=workers)
    if kk == 1:
        dist, idx = dist[:, None], idx[:, None]
    # recompute squared distances here: the same bits on every rank for the same points
    d2 = np.sum((tree.data[idx] - q[:, None, :]) ** 2, axis=2)
    order = np.lexsort((ids[idx], d2), axis=-1)[:, :k]
    idx = np.take_along_axis(idx, order, axis=1)
    d2 = np.take_along_axis(d2, order, axis=1)
    if owner is not None:
        owner.search_seconds += time.perf_counter() - t0
    return idx, d2, dist[:, -1]


class Nearest3Interpolator:
    """The paper's rule: linear interpolation on the three nearest particles."""

    name = "nearest3"
    search_seconds = 0.0

    def __init__(self, points: np.ndarray, ids: np.ndarray, workers: int = 1):
        if len(points) < 3:
            raise ValueError("nearest3 interpolation needs at least 3 particles")
        self.points, self.ids, self.workers = points, ids, workers
        self.tree = cKDTree(points)

    def __call__(self, q: np.ndarray) -> Interpolation:
        q = np.asarray(q, dtype=float)
        kk = min(8, len(self.points))
        idx, d2, reach = _sorted_neighbours(self.tree, self.ids, q, kk, self.workers, self)
        pts = self.points[idx]  # (Q, kk, 2)
        e = pts[:, 1] - pts[:, 0]
        f = pts[:, 2:] - pts[:, :1]
        cross = np.abs(e[:, None, 0] * f[..., 1] - e[:, None, 1] * f[..., 0])
        scale = np.maximum(d2[:, 1:2], d2[:, 2:]) + np.sum(e**2, axis=1)[:, None]
        ok = cross > 1e-10 * scale  # the third point makes a non-degenerate triangle
        if not np.all(ok.any(axis=1)):
            bad = q[~ok.any(axis=1)][0]
            raise ValueError(
                f"nearest3 interpolation: the 8 particles nearest to ({bad[0]:.6g}, "
                f"{bad[1]:.6g}) are collinear; use interpolation 'delaunay' or 'lsq'"
            )
        third = 2 + np.argmax(ok, axis=1)
        rows = np.arange(len(q))
        tri_idx = np.column_stack([idx[:, 0], idx[:, 1], idx[rows, third]])
        coef, _ = barycentric(self.points[tri_idx], q)
        return Interpolation(tri_idx.astype(np.int64), coef, reach)


def _tiebreak_offsets(ids: np.ndarray) -> np.ndarray:
    """A fixed pseudo-random offset in [−½, ½)² per global id (splitmix64 hash)."""
    z = ids.astype(np.uint64) + np.uint64(0x9E3779B97F4A7C15)
    with np.errstate(over="ignore"):
        z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
        z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
        z = z ^ (z >> np.uint64(31))
    lo = (z & np.uint64(0xFFFFFFFF)).astype(np.float64) / 2.0**32 - 0.5
    hi = (z >> np.uint64(32)).astype(np.float64) / 2.0**32 - 0.5
    return np.column_stack([lo, hi])


class DelaunayInterpolator:
    """Linear interpolation on the containing triangle of the Delaunay triangulation.

    Cocircular particles (every square of a grid) make the Delaunay triangulation
    ambiguous; the triangulation is taken of the particles moved by 1e-7 of the spacing in
    a direction fixed by each particle's global id, which makes it unique and the same on
    any number of ranks. Coefficients use the true positions.
    """

    name = "delaunay"
    search_seconds = 0.0

    def __init__(self, points: np.ndarray, ids: np.ndarray, spacing: float, workers: int = 1,
                 bounds: tuple[float, float, float, float] | None = None):
        if len(points) < 3:
            raise ValueError("delaunay interpolation needs at least 3 particles")
        self.points = points
        self.bounds = bounds
        moved = points + 1e-7 * spacing * _tiebreak_offsets(ids)
        self.tri = Delaunay(moved)
        simp = self.tri.simplices
        a, b, c = (points[simp[:, i]] for i in range(3))
        self.center, self.radius = _circumcircles(a, b, c)

    def __call__(self, q: np.ndarray) -> Interpolation:
        q = np.asarray(q, dtype=float)
        s = self.tri.find_simplex(q)
        if np.any(s < 0):
            bad = q[s < 0][0]
            raise ValueError(
                f"delaunay interpolation: point ({bad[0]:.6g}, {bad[1]:.6g}) lies outside the "
                "triangulated particles"
            )
        tri_idx = self.tri.simplices[s].astype(np.int64)
        coef, _ = barycentric(self.points[tri_idx], q)
        c, r = self.center[s], self.radius[s]
        if self.bounds is None:
            reach = np.hypot(*(q - c).T) + r
        else:
            # No particle lies outside the domain's box: only the part of the circumdisk
            # inside it must be empty. Thin triangles along ∂D have huge circumdisks that
            # lie almost wholly outside; clipping keeps their reach to a few spacings.
            x0, y0, x1, y1 = self.bounds
            # half-widths of the disk within the box's horizontal and vertical bands
            dy = np.maximum(np.maximum(y0 - c[:, 1], c[:, 1] - y1), 0.0)
            dx = np.maximum(np.maximum(x0 - c[:, 0], c[:, 0] - x1), 0.0)
            wx = np.sqrt(np.maximum(r**2 - dy**2, 0.0))
            wy = np.sqrt(np.maximum(r**2 - dx**2, 0.0))
            lo = np.maximum(c - np.column_stack([wx, wy]), [x0, y0])
            hi = np.minimum(c + np.column_stack([wx, wy]), [x1, y1])
            far = np.maximum(np.abs(lo - q), np.abs(hi - q))
            reach = np.hypot(far[:, 0], far[:, 1])
        return Interpolation(tri_idx, coef, reach)


def _circumcircles(a: np.ndarray, b: np.ndarray, c: np.ndarray):
    ba, ca = b - a, c - a
    d = 2.0 * (ba[:, 0] * ca[:, 1] - ba[:, 1] * ca[:, 0])
    nb, nc = np.sum(ba**2, axis=1), np.sum(ca**2, axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        ux = (ca[:, 1] * nb - ba[:, 1] * nc) / d
        uy = (ba[:, 0] * nc - ca[:, 0] * nb) / d
    r = np.hypot(ux, uy)
    bad = ~np.isfinite(r)
    r[bad] = np.inf  # a flat triangle: its reach is unbounded
    ux[bad] = uy[bad] = 0.0
    return a + np.column_stack([ux, uy]), r


def _monomial_exponents(degree: int) -> np.ndarray:
    return np.array([(d - j, j) for d in range(degree + 1) for j in range(d + 1)])


class LeastSquaresInterpolator:
    """Least-squares polynomial of total degree ``degree`` through the ``k`` nearest
    particles, evaluated at the query point.

    For query q with neighbours p_m, z_m = (p_m − q)/s (s = distance of the k-th
    neighbour) and Vandermonde V_ma = z_m^a; the value at q is e₀ᵀ (VᵀV)⁻¹ Vᵀ u, so the
    coefficients are c = V (VᵀV)⁻¹ e₀. VᵀV is built from the moments Σ_m z_m^(a+b).
    """

    name = "lsq"
    search_seconds = 0.0

    def __init__(self, points: np.ndarray, ids: np.ndarray, degree: int = 3, k: int = 20,
                 workers: int = 1):
        if degree not in (1, 2, 3, 4):
            raise ValueError(f"lsq degree must be 1, 2, 3 or 4, got {degree!r}")
        nm = n_monomials(degree)
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < nm:
            raise ValueError(
                f"lsq neighbours must be an integer ≥ {nm} (the number of monomials of degree "
                f"{degree}); got {k!r}. Typical: 12 for degree 2, 20 for degree 3"
            )
        if len(points) < k:
            raise ValueError(f"lsq interpolation needs at least {k} particles, got {len(points)}")
        self.points, self.ids = points, ids
        self.degree, self.k, self.workers = degree, int(k), workers
        self.tree = cKDTree(points)
        exps = _monomial_exponents(degree)
        self._exps = exps
        # G[a, b] = moment of exponent exps[a] + exps[b]; moments indexed by (px, py)
        self._gx = exps[:, None, 0] + exps[None, :, 0]
        self._gy = exps[:, None, 1] + exps[None, :, 1]

    def __call__(self, q: np.ndarray) -> Interpolation:
        q = np.asarray(q, dtype=float)
        n = len(q)
        k = self.k
        indices = np.empty((n, k), dtype=np.int64)
        coefs = np.empty((n, k))
        reach = np.empty(n)
        for lo in range(0, n, _CHUNK):
            hi = min(n, lo + _CHUNK)
            idx, d2, r = _sorted_neighbours(self.tree, self.ids, q[lo:hi], k, self.workers,
                                            self)
            indices[lo:hi] = idx
            reach[lo:hi] = r
            coefs[lo:hi] = self._fit(q[lo:hi], idx, d2)
        return Interpolation(indices, coefs, reach)

    def _fit(self, q: np.ndarray, idx: np.ndarray, d2: np.ndarray) -> np.ndarray:
        s = np.sqrt(d2[:, -1])[:, None]
        z = (self.points[idx] - q[:, None, :]) / s[..., None]  # (Q, k, 2)
        deg2 = 2 * self.degree
        px = np.empty((deg2 + 1, *z.shape[:2]))
        py = np.empty_like(px)
        px[0] = py[0] = 1.0
        for p in range(1, deg2 + 1):
            px[p] = px[p - 1] * z[..., 0]
            py[p] = py[p - 1] * z[..., 1]
        # moments M[a, b] = Σ_m x^a y^b for a + b ≤ 2·degree
        mom = np.zeros((len(q), deg2 + 1, deg2 + 1))
        for a in range(deg2 + 1):
            for b in range(deg2 + 1 - a):
                mom[:, a, b] = np.einsum("qk,qk->q", px[a], py[b])
        gram = mom[:, self._gx, self._gy]  # (Q, nm, nm)
        rhs = np.zeros((len(q), gram.shape[1]))
        rhs[:, 0] = 1.0
        try:
            sol = np.linalg.solve(gram, rhs[..., None])[..., 0]  # (VᵀV)⁻¹ e₀
        except np.linalg.LinAlgError:
            sol = np.full_like(rhs, np.nan)
        ex = self._exps
        vand = px[ex[:, 0]] * py[ex[:, 1]]  # (nm, Q, k)
        c = np.einsum("aqk,qa->qk", vand, sol)
        bad = ~np.isfinite(c).all(axis=1) | (np.abs(c).sum(axis=1) > 1e6)
        if np.any(bad):
            b = q[bad][0]
            raise ValueError(
                f"lsq interpolation: the {self.k} particles nearest to ({b[0]:.6g}, {b[1]:.6g}) "
                f"do not determine a degree-{self.degree} polynomial (nearly collinear); "
                "use more neighbours or a lower degree"
            )
        return c


def make_interpolator(name: str, points: np.ndarray, ids: np.ndarray, spacing: float,
                      degree: int = 3, neighbours: int = 20, workers: int = 1,
                      bounds: tuple[float, float, float, float] | None = None):
    """The interpolator called ``name`` over source particles ``points`` with global ``ids``.

    ``bounds``, a box containing every particle (the domain's), tightens the reported reach
    of ``delaunay``.
    """
    if name == "nearest3":
        return Nearest3Interpolator(points, ids, workers)
    if name == "delaunay":
        return DelaunayInterpolator(points, ids, spacing, workers, bounds)
    if name == "lsq":
        return LeastSquaresInterpolator(points, ids, degree, neighbours, workers)
    raise ValueError(f"interpolation must be one of {list(INTERPOLATIONS)}, got {name!r}")
