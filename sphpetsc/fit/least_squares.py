"""Vectorised least-squares fits of degree p in d variables, and their targets.

One fit per *centre* c (a particle, usually) to its K neighbours x_m: the polynomial P of
total degree p minimising Σ_m (P(x_m) − u_m)² on the scaled offsets z_m = (x_m − c)/s,
s = the distance of the farthest neighbour (so |z| ≤ 1 and the Vandermonde's columns are
of comparable size whatever the spacing). With V_mα = z_m^α (K × M) and V = QR (a
Householder QR, batched over the centres by LAPACK through numpy), the fitted
coefficients are a = R⁻¹ Qᵀ u, so any *linear target* T(P) = Σ_α φ_α a_α is

    T(P) = φᵀ R⁻¹ Qᵀ u = Σ_m c_m u_m,   c = Q R⁻ᵀ φ,

one triangular solve and one product per target, without forming (VᵀV)⁻¹ (whose
condition number is κ(V)²). The targets of the method (DESIGN.md) are functionals φ:

- the value at a point q: φ_α = ((q − c)/s)^α;
- the Laplacian at q: φ_α = Δz^α / s²;
- the gradient at q: φ_α = ∂_k z^α / s, one per k;
- the normal derivative n·∇ at q: Σ_k n_k ∂_k z^α / s;
- any linear combination of these (a quadrature sum of values, a Robin row): φ is linear.

Every target comes back in one shape: ``indices (Q, K)`` (the neighbours, the same for
all targets of a centre) and ``coefficients (Q, K)``. The fit is exact for polynomials of
degree ≤ p (least squares reproduces its own space), which the tests check to round-off.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from sphpetsc.fit import monomials
from sphpetsc.fit.constants import RANK
from sphpetsc.neighbours.knn import k_nearest

__all__ = ["RANK_TOLERANCE", "LocalFits", "fit", "forward_substitution", "nearest_neighbours",
           "qr_with_rank"]

#: V counts as rank deficient when some |R_jj| < RANK_TOLERANCE · ‖V_j‖ (the 2D rules'
#: :data:`~sphpetsc.fit.constants.RANK`).
RANK_TOLERANCE = RANK
_CHUNK = 4096  # centres per batch of the QR (bounds the (Q, K, M) temporaries)


def forward_substitution(r: np.ndarray, f: np.ndarray) -> np.ndarray:
    """y = R⁻ᵀ fᵀ for upper triangular R (Q, M, M) and functionals f (Q, T, M): (Q, M, T).

    Vectorised over the centres: M small steps instead of a batched LAPACK solve, whose
    threads thrash on a loaded machine (measured: 5.9 s against 0.04 s for 1,024 systems
    of 56 under load 6 on 2 cores); a zero pivot gives inf/NaN, silently.
    """
    m = r.shape[1]
    y = np.empty((len(r), m, f.shape[1]))
    with np.errstate(invalid="ignore", divide="ignore"):
        for j in range(m):
            acc = f[:, :, j]
            if j:
                acc = acc - np.einsum("ql,qlt->qt", r[:, :j, j], y[:, :j, :])
            y[:, j, :] = acc / r[:, j, j, None]
    return y


def nearest_neighbours(points: np.ndarray, centres: np.ndarray, k: int,
                       ids: np.ndarray | None = None, extra: int = 8,
                       tree: cKDTree | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The k nearest points of each centre, ties at equal distance broken by ``ids``
    (default: the position): :func:`sphpetsc.neighbours.knn.k_nearest` over ``k + extra``
    candidates.

    ``tree`` is a prebuilt ``cKDTree(points)`` (callers that query in batches reuse one).

    Returns
    -------
    (indices (Q, k), distances (Q, k))
        Sorted by distance, then id.
    """
    points = np.asarray(points, dtype=float)
    centres = np.asarray(centres, dtype=float)
    ids = np.arange(len(points)) if ids is None else np.asarray(ids)
    idx, d2, _ = k_nearest(points, ids, centres, k, tree, extra)
    return idx, np.sqrt(d2)


@dataclass
class LocalFits:
    """QR fits of degree ``degree`` around Q centres (see the module docstring).

    Attributes
    ----------
    indices : ndarray (Q, K)
        The neighbours of each centre (into the points given to :func:`fit`).
    centres : ndarray (Q, d)
    scale : ndarray (Q,)
        s, the distance of each centre's farthest neighbour.
    q, r : ndarray (Q, K, M), (Q, M, M)
        The thin QR factors of the Vandermonde matrices.
    rank : ndarray (Q,)
        min_j |R_jj| / ‖V_j‖: the fit is determined where it exceeds
        :data:`RANK_TOLERANCE`.
    degree : int
    """

    indices: np.ndarray
    centres: np.ndarray
    scale: np.ndarray
    q: np.ndarray
    r: np.ndarray
    rank: np.ndarray
    degree: int

    @property
    def determined(self) -> np.ndarray:
        """True where the neighbours determine a polynomial of the degree."""
        return self.rank > RANK_TOLERANCE

    @property
    def dim(self) -> int:
        return self.centres.shape[1]

    def coefficients(self, phi: np.ndarray) -> np.ndarray:
        """c = Q R⁻ᵀ φ for functionals φ (Q, ..., M) → (Q, ..., K)."""
        phi = np.asarray(phi, dtype=float)
        shape = phi.shape
        nq, m = shape[0], shape[-1]
        f = phi.reshape(nq, -1, m)  # (Q, T, M)
        r = self.r
        # an undetermined fit gets a placeholder R (identity) so the solve runs; its
        # coefficients are garbage and the caller sees ``determined`` False
        bad = ~self.determined
        if bad.any():
            r = r.copy()
            r[bad] = np.eye(m)
        y = forward_substitution(r, f)
        c = np.transpose(self.q @ y, (0, 2, 1))  # (Q, T, K)
        return c.reshape(*shape[:-1], self.q.shape[1])

    # -- targets: each returns (indices (Q, K), coefficients (Q, [P, …,] K))

    def _z(self, at: np.ndarray | None) -> np.ndarray:
        if at is None:
            return np.zeros((len(self.centres), 1, self.dim))
        at = np.asarray(at, dtype=float)
        if at.ndim == 2:
            at = at[:, None, :]
        return (at - self.centres[:, None, :]) / self.scale[:, None, None]

    def value(self, at: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The fitted value at points ``at`` (Q, P, d) (or (Q, d)): coefficients (Q, P, K)."""
        phi = monomials.values(self._z(at), self.degree)
        c = self.coefficients(phi)
        return self.indices, c if np.asarray(at).ndim == 3 else c[:, 0]

    def laplacian(self, at: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """ΔP at the centres (default) or at points ``at`` (Q, d): coefficients (Q, K)."""
        phi = monomials.laplacians(self._z(at), self.degree)[:, 0]
        return self.indices, self.coefficients(phi / self.scale[:, None] ** 2)

    def gradient(self, at: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """∇P at the centres (or ``at`` (Q, d)): coefficients (Q, d, K)."""
        phi = monomials.gradients(self._z(at), self.degree)[:, 0]  # (Q, d, M)
        return self.indices, self.coefficients(phi / self.scale[:, None, None])

    def normal_derivative(self, normals: np.ndarray, at: np.ndarray | None = None
                          ) -> tuple[np.ndarray, np.ndarray]:
        """n·∇P at the centres (or ``at``) for unit ``normals`` (Q, d): coefficients (Q, K)."""
        g = monomials.gradients(self._z(at), self.degree)[:, 0]  # (Q, d, M)
        phi = np.einsum("qd,qdm->qm", np.asarray(normals, dtype=float), g)
        return self.indices, self.coefficients(phi / self.scale[:, None])

    def weighted_values(self, at: np.ndarray, weights: np.ndarray
                        ) -> tuple[np.ndarray, np.ndarray]:
        """Σ_j weights_j P(at_j) for points ``at`` (Q, P, d) and ``weights`` (Q, P): one
        functional (the quadrature sum of a row), so one solve: coefficients (Q, K)."""
        phi = np.einsum("qp,qpm->qm", np.asarray(weights, dtype=float),
                        monomials.values(self._z(at), self.degree))
        return self.indices, self.coefficients(phi)


def fit(points: np.ndarray, centres: np.ndarray, indices: np.ndarray, degree: int
        ) -> LocalFits:
    """QR fits of total degree ``degree`` around ``centres`` (Q, d) to the points
    ``indices`` (Q, K) of ``points`` (n, d).

    Parameters
    ----------
    points : ndarray (n, d)
        d = 2 or 3.
    centres : ndarray (Q, d)
    indices : ndarray (Q, K)
        K ≥ the number of monomials.
    degree : int

    Returns
    -------
    LocalFits

    Raises
    ------
    ValueError
        If K is below the number of monomials.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> pts = rng.random((200, 3))
    >>> idx = nearest_neighbours(pts, pts[:5], 30)[0]
    >>> f = fit(pts, pts[:5], idx, 2)
    >>> u = pts[:, 0] ** 2 + pts[:, 1] * pts[:, 2]
    >>> i, c = f.laplacian()
    >>> np.allclose((c * u[i]).sum(axis=1), 2.0)
    True
    """
    points = np.asarray(points, dtype=float)
    centres = np.asarray(centres, dtype=float).reshape(-1, points.shape[1])
    indices = np.asarray(indices, dtype=np.int64)
    dim = points.shape[1]
    nm = monomials.n_monomials(degree, dim)
    if indices.shape[1] < nm:
        raise ValueError(f"a degree-{degree} fit in {dim}D needs at least {nm} neighbours "
                         f"(monomials), got {indices.shape[1]}")
    nq, k = indices.shape
    qs = np.empty((nq, k, nm))
    rs = np.empty((nq, nm, nm))
    rank = np.empty(nq)
    scale = np.empty(nq)
    for lo in range(0, nq, _CHUNK):
        hi = min(nq, lo + _CHUNK)
        off = points[indices[lo:hi]] - centres[lo:hi, None, :]
        s = np.sqrt((off**2).sum(axis=2)).max(axis=1)
        s = np.where(s > 0, s, 1.0)
        scale[lo:hi] = s
        vand = monomials.values(off / s[:, None, None], degree)  # (q, K, M)
        qs[lo:hi], rs[lo:hi], rank[lo:hi] = qr_with_rank(vand)
    return LocalFits(indices, centres, scale, qs, rs, rank, int(degree))


def qr_with_rank(vand: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The thin QR of a batch of Vandermonde matrices (Q, K, M) and each one's rank
    measure min_j |R_jj| / ‖V_j‖ (0 where a column vanishes): :attr:`LocalFits.rank`."""
    qq, rr = np.linalg.qr(vand)
    with np.errstate(invalid="ignore", divide="ignore"):
        rank = (np.abs(np.diagonal(rr, axis1=1, axis2=2))
                / np.linalg.norm(vand, axis=1)).min(axis=1)
    return qq, rr, np.nan_to_num(rank, nan=0.0)
