"""The compiled stencil kernel (sphpetsc.compiled) against the numpy path and plain
references: the same neighbours, coefficients and reach for degrees 1–4, exactness and
np.linalg.lstsq agreement for the QR degrees 5–7, both search paths (certified first block,
regrown block), and the near-singular report."""

from __future__ import annotations

import numpy as np
import pytest

from sphpetsc import UnitSquare, generate
from sphpetsc.compiled import CompiledLeastSquares, build_cells, lsq_around
from sphpetsc.interpolation import LeastSquaresInterpolator, _monomial_exponents, n_monomials
from sphpetsc.quadrature import circle_rule
from sphpetsc.stencil import smoothing_lengths

DOM = UnitSquare()
DEFAULT_K = {1: 6, 2: 12, 3: 20, 4: 20}


def _particles(layout: str, n: int = 800):
    return generate(DOM, n, layout, seed=3)


def _stencil_queries(p, nq: int = 7, extrapolate: bool = False):
    """Centres and queries as the stencil makes them: x_i + h ξ_j, h = 2·dx shrunk near ∂D
    like assemble_rows, the nodes on or outside ∂D left out through ``valid``. With
    ``extrapolate``, plain h = 2·dx and every node kept: nodes beyond the cloud's edge."""
    rows = np.flatnonzero(~p.boundary)
    rule = circle_rule(nq)
    xi = rule.points[1:]
    centres = p.points[rows]
    if extrapolate:
        q = centres[:, None, :] + 2 * p.spacing * xi[None]
        return centres, q, np.ones(q.shape[:2], dtype=bool)
    h = smoothing_lengths(centres, DOM, 2 * p.spacing, rule.rho_max)
    q = centres[:, None, :] + h[:, None, None] * xi[None]
    valid = DOM.distance(q.reshape(-1, 2)).reshape(q.shape[:2]) > 1e-3 * p.spacing
    return centres, q, valid


def _edge_queries(p, m: int = 400):
    """Queries in a band around the edge of the point cloud, corners included."""
    rng = np.random.default_rng(7)
    t = rng.random(m)
    off = rng.uniform(-2, 2, m) * p.spacing
    side = rng.integers(0, 4, m)
    x = np.where(side < 2, t, np.where(side == 2, off, 1 + off))
    y = np.where(side < 2, np.where(side == 0, off, 1 + off), t)
    q = np.column_stack([x, y])
    q[:8] = [[0, 0], [1, 0], [0, 1], [1, 1], [-0.01, -0.01], [1.01, 1.01], [0.5, -0.02],
             [0.0, 0.5]]
    return q, q[:, None, :]


def _canonical(points, ids, q, idx):
    """Rows of idx reordered by (d², id) with d² computed as the kernel does."""
    d = points[idx] - q[:, None, :]
    d2 = d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1]
    order = np.lexsort((ids[idx], d2), axis=-1)
    return order, np.take_along_axis(d2, order, axis=1)


def _brute(points, ids, q, k):
    """All particles sorted by (d², id): the k nearest and the k-th squared distance."""
    d = points[None, :, :] - q[:, None, :]
    d2 = d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1]
    order = np.lexsort((np.broadcast_to(ids, d2.shape), d2), axis=-1)[:, :k]
    return order, np.take_along_axis(d2, order[:, -1:], axis=1)[:, 0]


def _rounding_tolerance(points, q, idx, reach, coef, degree):
    """Per row: 1e-15 · cond(VᵀV) · max(1, max|c|), at least 1e-12 — what two correct
    normal-equation solves may differ by (their moments are summed in different orders)."""
    ex = _monomial_exponents(degree)
    z = (points[idx] - q[:, None, :]) / reach[:, None, None]
    vand = z[..., 0, None] ** ex[:, 0] * z[..., 1, None] ** ex[:, 1]
    cond = np.linalg.cond(np.einsum("qka,qkb->qab", vand, vand))
    return np.maximum(1e-12, 1e-15 * cond * np.maximum(1.0, np.abs(coef).max(axis=1)))


def _vandermonde(points, q, idx, reach, degree):
    ex = _monomial_exponents(degree)
    z = (points[idx] - q[:, None, :]) / reach[:, None, None]
    return z[..., 0, None] ** ex[:, 0] * z[..., 1, None] ** ex[:, 1]


def _drop_singular(p, q, valid, degree, k):
    """``valid`` without the stencils the kernel refuses and the ill-conditioned ones
    (Σ|c| > 1e4: beyond the cloud's edge fits extrapolate). Every refused stencil must be
    near-singular: Σ|c| > 1e6, or V rank deficient (on a grid the k nearest may lie on
    ≤ degree lines; then c is arbitrary and Σ|c| may well be small)."""
    valid = np.ones(q.shape[:2], dtype=bool) if valid is None else valid.copy()
    idx, coef, reach, bad, err = lsq_around(build_cells(p.points, p.ids, k), degree, k, q,
                                            valid, return_error=True)
    total = np.abs(coef).sum(axis=1)
    assert np.array_equal(bad, ~((total <= 1e6) & (err <= 1e-4)))
    rows = np.flatnonzero(bad)[:50]
    if len(rows):
        sv = np.linalg.svd(_vandermonde(p.points, q[valid][rows], idx[rows], reach[rows],
                                        degree), compute_uv=False)
        assert np.all((total[rows] > 1e6) | (sv[:, -1] < 1e-12 * sv[:, 0]))
    ok = (total <= 1e4) & ~bad
    # rank-deficient V with q on the null polynomial's lines (a grid row): the value at q
    # is determined and the kernel gives it, the numpy path's Cholesky may break down
    sv = np.linalg.svd(_vandermonde(p.points, q[valid], idx, reach, degree), compute_uv=False)
    ok &= sv[:, -1] > 1e-12 * sv[:, 0]
    assert ok.mean() > 0.3
    valid[valid] = ok
    return valid


def _assert_matches_numpy(p, centres, q, valid, degree, k, coef_tol=None):
    """``coef_tol`` None: the rounding tolerance of :func:`_rounding_tolerance`."""
    valid = _drop_singular(p, q, valid, degree, k)
    ref = LeastSquaresInterpolator(p.points, p.ids, degree, k).around(centres, q, valid)
    got = CompiledLeastSquares(p.points, p.ids, degree, k).around(centres, q, valid)
    qv = q.reshape(-1, 2) if valid is None else q[valid]
    # the kernel's rows are in (d², id) order; the numpy path's order within a row is
    # its candidate order, so it is brought to (d², id) order before comparing
    order, d2 = _canonical(p.points, p.ids, qv, ref.indices)
    ref_idx = np.take_along_axis(ref.indices, order, axis=1)
    ref_coef = np.take_along_axis(ref.coefficients, order, axis=1)
    assert np.array_equal(got.indices, ref_idx)
    assert np.all(np.diff(d2, axis=1) >= 0)
    dev = np.abs(got.coefficients - ref_coef).max(axis=1)
    if coef_tol is None:
        qv2 = qv.reshape(-1, 2)
        coef_tol = _rounding_tolerance(p.points, qv2, got.indices, got.reach, ref_coef,
                                       degree)
    assert np.all(dev <= coef_tol), (dev.max(), np.max(dev / coef_tol))
    np.testing.assert_allclose(got.reach, ref.reach, rtol=1e-14, atol=0)
    # the reach is the k-th distance of the brute-force search, bit for bit
    _, d2k = _brute(p.points, p.ids, qv[::37], k)
    assert np.array_equal(got.reach[::37], np.sqrt(d2k))


@pytest.mark.parametrize("layout", ["halton", "jitter", "grid"])
@pytest.mark.parametrize("degree", [1, 2, 3, 4])
def test_matches_numpy_path_stencil_queries(layout, degree):
    """The stencil's own queries: to 1e-12 for degrees 1–3. Degree 4's Gram matrices reach
    cond ~1e10 on Halton points, so it gets the rounding tolerance (both paths are then
    ~1e-10 from the extended-precision answer, neither systematically nearer)."""
    p = _particles(layout)
    centres, q, valid = _stencil_queries(p)
    tol = 1e-12 if degree < 4 else None
    _assert_matches_numpy(p, centres, q, valid, degree, DEFAULT_K[degree], tol)


@pytest.mark.parametrize("layout", ["halton", "grid"])
@pytest.mark.parametrize("degree,k", [(1, 6), (2, 12), (3, 20), (4, 25)])
def test_matches_numpy_path_edge_queries(layout, degree, k):
    """Queries on and beyond the cloud's edge (extrapolating fits, large |c|): the same
    neighbours and reach, coefficients within the rounding tolerance."""
    p = _particles(layout)
    centres, q = _edge_queries(p)
    _assert_matches_numpy(p, centres, q, None, degree, k)
    centres, q, valid = _stencil_queries(p, extrapolate=True)
    _assert_matches_numpy(p, centres, q, valid, degree, k)


@pytest.mark.parametrize("degree,k", [(5, 30), (6, 40), (7, 50)])
@pytest.mark.parametrize("layout", ["halton", "jitter"])
def test_qr_degrees_exact_and_lstsq(degree, k, layout):
    """Degrees 5–7 (Householder QR). Not on a grid: there the k nearest of most points lie
    on ≤ degree lines of the grid and the fit is singular (the report is tested below)."""
    p = _particles(layout, 1500)
    _, q, valid = _stencil_queries(p, 21)
    qv = q[valid][::60]
    valid = _drop_singular(p, qv[:, None, :], None, degree, k)
    qv = qv[valid[:, 0]]
    got = CompiledLeastSquares(p.points, p.ids, degree, k)(qv)
    # neighbours: the brute-force k nearest, in (d², id) order
    idx, d2k = _brute(p.points, p.ids, qv, k)
    assert np.array_equal(got.indices, idx)
    assert np.array_equal(got.reach, np.sqrt(d2k))
    # reference: the minimum-norm least-squares fit by np.linalg.lstsq (SVD)
    ex = _monomial_exponents(degree)
    z = (p.points[idx] - qv[:, None, :]) / got.reach[:, None, None]
    vand = _vandermonde(p.points, qv, idx, got.reach, degree)
    ref = np.array([np.linalg.lstsq(v, np.eye(k), rcond=None)[0][0] for v in vand])
    assert np.abs(got.coefficients - ref).max() < 1e-10
    # exactness: every monomial of the fit's degree (in z) is reproduced at q (z = 0) ...
    moments = np.einsum("qk,qka->qa", got.coefficients, vand)
    assert np.abs(moments - np.eye(len(ex))[0]).max() < 1e-10
    # ... so is a random polynomial in x, y; one degree more is not (the check can fail)
    rng = np.random.default_rng(degree)
    a = rng.standard_normal(len(ex))
    u = (p.points[:, 0, None] ** ex[:, 0] * p.points[:, 1, None] ** ex[:, 1]) @ a
    uq = (qv[:, 0, None] ** ex[:, 0] * qv[:, 1, None] ** ex[:, 1]) @ a
    err = np.abs(np.sum(got.coefficients * u[got.indices], axis=1) - uq)
    assert err.max() < 1e-10 * np.abs(u).max()
    high = np.einsum("qk,qk->q", got.coefficients, z[..., 1] ** (degree + 1))
    assert np.abs(high).max() > 1e-3


@pytest.mark.parametrize("beta", [0.05, 0.4, 4.0])
def test_search_paths_give_one_answer(beta):
    """A first block far too small (regrown, doubled while it holds < k) or far too large
    gives the same answer as the default; clustered points vary the density 100-fold."""
    rng = np.random.default_rng(11)
    pts = np.vstack([rng.random((600, 2)), 0.3 + 0.01 * rng.random((600, 2)),
                     [[5.0, 5.0], [5.0, 5.1]]])  # two far outliers: a mostly empty grid
    ids = rng.permutation(len(pts)) * 3
    cells = build_cells(pts, ids, 20)
    q = np.vstack([pts[::9] + 1e-3, [[0.3, 0.3], [5.0, 5.05], [2.5, 2.5], [-1.0, 0.2]]])
    idx, coef, reach, bad = lsq_around(cells, 3, 20, q, beta=beta)
    assert not bad.any()
    ref_idx, d2k = _brute(pts, ids, q, 20)
    assert np.array_equal(idx, ref_idx)
    assert np.array_equal(reach, np.sqrt(d2k))
    _, coef0, _, _ = lsq_around(cells, 3, 20, q)
    assert np.array_equal(coef, coef0)


def test_ties_on_a_grid_broken_by_id():
    """A query at a grid node's centre of symmetry has exact ties at the k-th distance:
    the smaller global ids win, whatever the storage order."""
    g = np.arange(8.0)
    pts = np.column_stack([np.repeat(g, 8), np.tile(g, 8)])
    rng = np.random.default_rng(2)
    ids = rng.permutation(64) + 100
    perm = rng.permutation(64)
    q = np.array([[3.5, 3.5], [3.0, 3.0], [0.0, 0.0]])
    for k in (6, 9, 12):
        a = CompiledLeastSquares(pts, ids, 1, k)(q)
        b = CompiledLeastSquares(pts[perm], ids[perm], 1, k)(q)
        assert np.array_equal(ids[a.indices], ids[perm][b.indices])
        assert np.array_equal(a.indices, _brute(pts, ids, q, k)[0])


@pytest.mark.parametrize("degree,k", [(2, 12), (3, 20), (5, 30)])
def test_collinear_neighbours_raise_one_line(degree, k):
    pts = np.column_stack([np.linspace(0, 1, 60), np.linspace(0, 1, 60) * 0.5])
    itp = CompiledLeastSquares(pts, np.arange(60), degree, k)
    with pytest.raises(ValueError, match=r"^lsq interpolation: the \d+ particles nearest to "
                       r"\(0\.5, 0\.3\) do not determine a degree-\d polynomial"):
        itp(np.array([[0.5, 0.3]]))
    # the first bad query is the one reported
    cells = build_cells(pts, np.arange(60), k)
    _, _, _, bad = lsq_around(cells, degree, k, np.array([[0.5, 0.3], [0.1, 0.1]]))
    assert bad.all()


def test_bad_arguments():
    pts = np.random.default_rng(0).random((50, 2))
    with pytest.raises(ValueError, match="degree must be an integer 1 … 7"):
        CompiledLeastSquares(pts, np.arange(50), 8, 60)
    with pytest.raises(ValueError, match=f"≥ {n_monomials(5)}"):
        CompiledLeastSquares(pts, np.arange(50), 5, 20)
    with pytest.raises(ValueError, match="at least 30 particles"):
        CompiledLeastSquares(pts[:20], np.arange(20), 5, 30)
    with pytest.raises(ValueError, match="must be finite"):
        build_cells(np.array([[0.0, np.nan]]), np.arange(1))
