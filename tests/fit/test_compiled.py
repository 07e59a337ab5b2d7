"""The compiled stencil kernel (sphpetsc.fit.compiled) against the numpy path and plain
references: the same neighbours, coefficients and reach for degrees 1–4, exactness and
np.linalg.lstsq agreement for the QR degrees 5–7, both search paths (certified first block,
regrown block), and the near-singular report."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from sphpetsc import UnitSquare, generate, get_problem, get_scheme
from sphpetsc.discretisation.circle_rules import circle_rule
from sphpetsc.discretisation.stencil import smoothing_lengths
from sphpetsc.fit.compiled import CompiledLeastSquares, lsq_around
from sphpetsc.fit.interpolation import Interpolator, LeastSquaresInterpolator
from sphpetsc.fit.monomials import exponents, n_monomials
from sphpetsc.neighbours.cells import build_cells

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
    ex = exponents(degree, 2)
    z = (points[idx] - q[:, None, :]) / reach[:, None, None]
    vand = z[..., 0, None] ** ex[:, 0] * z[..., 1, None] ** ex[:, 1]
    cond = np.linalg.cond(np.einsum("qka,qkb->qab", vand, vand))
    return np.maximum(1e-12, 1e-15 * cond * np.maximum(1.0, np.abs(coef).max(axis=1)))


def _vandermonde(points, q, idx, reach, degree):
    ex = exponents(degree, 2)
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
    ex = exponents(degree, 2)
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
    with pytest.raises(ValueError, match=r"degree must be one of \[1, 2, 3, 4, 5, 6, 7\]"):
        CompiledLeastSquares(pts, np.arange(50), 8, 60)
    with pytest.raises(ValueError, match=f"≥ {n_monomials(5)}"):
        CompiledLeastSquares(pts, np.arange(50), 5, 20)
    with pytest.raises(ValueError, match="at least 30 particles"):
        CompiledLeastSquares(pts[:20], np.arange(20), 5, 30)
    with pytest.raises(ValueError, match="must be finite"):
        build_cells(np.array([[0.0, np.nan]]), np.arange(1))


# ------------------------------------------------------------------ the default path, lsqp


def _rows(p, scheme, backend, row_scaling="unit"):
    from sphpetsc.discretisation.stencil import assemble_rows
    from sphpetsc.fit.interpolation import make_interpolator

    itp = make_interpolator(scheme.interpolation, p.points, p.ids, p.spacing, scheme.degree,
                            scheme.neighbours, backend=backend)
    rows = np.flatnonzero(~p.boundary)
    return itp, assemble_rows(p.points, p.boundary, p.ids, rows, DOM, get_problem("u3"),
                              scheme, p.spacing, interpolator=itp, row_scaling=row_scaling)


@pytest.mark.parametrize("preset,interpolation,layout,n", [
    ("lsq", "lsq", "halton", 500), ("lsq4", "lsq", "grid", 500),
    ("lsq4", "lsq", "jitter", 500), ("lsq6", "lsq", "grid", 400),
    ("lsq", "lsqp", "grid", 500), ("lsq4", "lsqp", "halton", 500),
    ("lsq6", "lsqp", "jitter", 400), ("lsq4", "lsqpa", "grid", 500)])
def test_assembled_rows_match_numpy_path(preset, interpolation, layout, n):
    """The default (compiled) path against the numpy reference, as assembled rows (the
    order within a row differs): to 1e-12 of the row's size (degree 7: 2e-11), widened
    fits included (on a grid, lsq4's and lsq6's nodes next to ∂D widen); the same reach."""
    p = generate(DOM, n, layout, seed=3)
    scheme = replace(get_scheme(preset), interpolation=interpolation)
    itp_a, a = _rows(p, scheme, "numpy")
    itp_b, b = _rows(p, scheme, "numba")
    assert type(itp_b).__module__ == "sphpetsc.fit.compiled"
    assert type(itp_a).__module__ in ("sphpetsc.fit.per_node", "sphpetsc.fit.per_particle")
    ma, mb = a.to_scipy(len(p.points)), b.to_scipy(len(p.points))
    size = abs(ma).max(axis=1).toarray()[:, 0]
    dev = abs(ma - mb).max(axis=1).toarray()[:, 0]
    # degree 7: two Householder QRs of the same V differ by ~κ(V)·ε, κ(V) up to ~1e4 here
    tol = 1e-12 if scheme.degree <= 5 else 2e-11
    assert np.all(dev <= tol * size), np.max(dev / size)
    np.testing.assert_allclose(b.rhs, a.rhs, rtol=tol, atol=tol * np.abs(a.rhs).max())
    np.testing.assert_allclose(b.reach, a.reach, rtol=1e-14, atol=0)


class _GeneralPath(Interpolator):
    """The compiled interpolator without its whole-row kernel: assemble_rows then takes its
    general path (``around`` + the numpy merge and CSR builder)."""

    name = "general"

    def __init__(self, itp):
        self.itp = itp
        self.around = itp.around

    def __call__(self, q):
        return self.itp(q)


@pytest.mark.parametrize("preset,domain,layout,n,option", [
    ("lsq", "square", "halton", 600, {}),
    ("lsq", "disk", "jitter", 600, {"smoothing": "local"}),
    ("lsq", "polygon", "halton", 600, {"boundary": "floor"}),
    ("lsq", "square", "grid", 400, {"row_scaling": "none"}),
    ("lsq4", "disk", "halton", 500, {}),
    ("lsq4", "square", "grid", 500, {}),  # nodes next to ∂D widen: those rows fall back
    ("lsq6", "polygon", "jitter", 400, {"smoothing": "local"}),
    ("lsq4p", "square", "halton", 600, {}),
    ("lsq4p", "disk", "jitter", 600, {}),
    ("lsq4p", "polygon", "halton", 600, {"boundary": "floor"}),
    ("lsq4p", "square", "grid", 500, {"row_scaling": "none"}),
    ("lsq4p", "square", "random", 2000, {}),  # Lebesgue refits and poor rows widened
    ("lsq6p", "disk", "halton", 500, {})])
def test_whole_row_kernel_matches_general_path(preset, domain, layout, n, option):
    """The one-pass rows (CompiledLeastSquares.assemble_chunk per node,
    CompiledPerParticle's one functional per row) against the same fits merged by numpy
    (the general path) and against the numpy reference: the same matrix, right-hand side
    and reach to 1e-12 of each row's size, near ∂D, with local h, the floor boundary rule,
    unscaled rows, curved and polygonal boundaries, the preset's Lebesgue bound."""
    from sphpetsc import Disk, Polygon
    from sphpetsc.discretisation.stencil import assemble_rows
    from sphpetsc.fit.interpolation import make_interpolator

    dom = {"square": DOM, "disk": Disk(0.5, 0.5, 0.5),
           "polygon": Polygon([(0, 0), (1, 0), (1, 0.4), (0.5, 0.4), (0.5, 1), (0, 1)])}[domain]
    option = dict(option)
    scaling = option.pop("row_scaling", "unit")
    scheme = get_scheme(preset, **option)
    if layout == "random":
        from sphpetsc.particles.arrays import from_arrays

        p = from_arrays(dom, 0.001 + 0.998 * np.random.default_rng(1).random((n, 2)))
    else:
        p = generate(dom, n, layout, seed=5)
    rows = np.flatnonzero(~p.boundary)
    out = []
    for backend, wrap in (("numba", False), ("numba", True), ("numpy", False)):
        itp = make_interpolator(scheme.interpolation, p.points, p.ids, p.spacing,
                                scheme.degree, scheme.neighbours, bounds=dom.bounds,
                                backend=backend, lebesgue=scheme.lebesgue)
        assert (backend == "numba") == (itp.assemble_chunk is not None)
        out.append(assemble_rows(p.points, p.boundary, p.ids, rows, dom, get_problem("u3"),
                                 scheme, p.spacing, row_scaling=scaling,
                                 interpolator=_GeneralPath(itp) if wrap else itp))
    fused, general, ref = out
    mf = fused.to_scipy(len(p.points))
    size = abs(mf).max(axis=1).toarray()[:, 0]
    assert np.all(size > 0)
    # against numpy: two normal-equation solvers of the same fit (1e-12); degree 7, two
    # QRs (2e-11); the floor rule's nodes outside D extrapolate, cond(VᵀV) larger (1e-11)
    tol_ref = 1e-12 if scheme.degree <= 5 else 2e-11
    if scheme.boundary == "floor":
        tol_ref = 1e-11
    # against the general path: the same fits; the per-particle kernel solves R⁻ᵀφ for all
    # nodes at once (another rounding order than node by node), which the degree-7 fits'
    # conditioning lifts to ~6e-13 of a row (lsq6p; 4e-15 at degree 5)
    tol_general = 1e-13 if scheme.degree <= 5 else 2e-12
    for other, tol in ((general, tol_general), (ref, tol_ref)):
        dev = abs(mf - other.to_scipy(len(p.points))).max(axis=1).toarray()[:, 0]
        assert np.all(dev <= tol * size), np.max(dev / size)
        np.testing.assert_allclose(fused.rhs, other.rhs, rtol=tol,
                                   atol=tol * np.abs(other.rhs).max())
        np.testing.assert_allclose(fused.reach, other.reach, rtol=1e-14, atol=0)
    # the same sparsity: sorted unique columns, exact zeros dropped alike
    assert np.array_equal(fused.indptr, general.indptr)
    assert np.array_equal(fused.indices, general.indices)


def test_whole_row_kernel_stops_before_an_undetermined_row():
    """Without widening, the one-pass rows stop before the first row with a node whose k
    nearest lie on a line (the general path then raises the one-line error); the rows
    before it are complete."""
    rng = np.random.default_rng(0)
    far = rng.uniform(0.0, 1.0, (200, 2))
    far[:, 1] += 2.0
    pts = np.r_[np.c_[np.linspace(0.0, 1.0, 40), np.zeros(40)], far]
    itp = CompiledLeastSquares(pts, np.arange(len(pts)), 3, 20)
    assert not itp.widen
    rows = np.array([100, 150, 5])  # the third row's nodes sit on the line
    xr = np.r_[pts[100:101], pts[150:151], [[0.5, 0.0]]]
    q = xr[:, None, :] + np.array([[0.01, 0.0], [-0.01, 0.0]])[None]
    valid = np.ones((3, 2), dtype=bool)
    w = np.ones((3, 2))
    is_bnd = np.zeros(len(pts) + 1, dtype=bool)
    is_bnd[-1] = True
    done, counts, cols, vals, _, _ = itp.assemble_chunk(
        rows, xr, q, valid, w, w.sum(axis=1), None, is_bnd, np.zeros(len(pts) + 1))
    assert done == 2 and len(counts) == 2 and counts.sum() == len(cols) == len(vals)
    with pytest.raises(ValueError, match="do not determine"):
        itp.around(xr[2:], q[2:])


def test_backend_choice(monkeypatch):
    from sphpetsc.fit.compiled import CompiledPerParticle
    from sphpetsc.fit.interpolation import PerParticleLeastSquares, make_interpolator

    p = _particles("halton", 200)
    args = (p.points, p.ids, p.spacing, 3, 20)
    assert isinstance(make_interpolator("lsq", *args), CompiledLeastSquares)
    assert isinstance(make_interpolator("lsqp", *args), CompiledPerParticle)
    assert isinstance(make_interpolator("lsq", *args, backend="numpy"),
                      LeastSquaresInterpolator)
    # a fit recipe that is not the degree's default is the numpy path's
    assert isinstance(make_interpolator("lsq", *args, fit="qr"), LeastSquaresInterpolator)
    monkeypatch.setenv("SPHPETSC_BACKEND", "numpy")
    assert isinstance(make_interpolator("lsqp", *args), PerParticleLeastSquares)
    assert isinstance(make_interpolator("lsqp", *args, backend="numba"), CompiledPerParticle)
    monkeypatch.setenv("SPHPETSC_BACKEND", "fortran")
    with pytest.raises(ValueError, match=r"^SPHPETSC_BACKEND must be one of \['auto', "
                       r"'numba', 'numpy'\], got 'fortran'$"):
        make_interpolator("lsq", *args)
    # the older name is still read, the new one first
    monkeypatch.delenv("SPHPETSC_BACKEND")
    monkeypatch.setenv("SPHPETSC_KERNEL", "numpy")
    assert isinstance(make_interpolator("lsqp", *args), PerParticleLeastSquares)
    monkeypatch.setenv("SPHPETSC_BACKEND", "numba")
    assert isinstance(make_interpolator("lsqp", *args), CompiledPerParticle)


def _fitted_polynomial(p, centre, u, degree, k):
    """The least-squares polynomial of ``u`` on the k nearest of ``centre`` (brute force,
    np.linalg.lstsq): its value and its Laplacian at the centre."""
    order, d2k = _brute(p.points, p.ids, centre[None], k)
    s = np.sqrt(d2k[0])
    ex = exponents(degree, 2)
    z = (p.points[order[0]] - centre) / s
    vand = z[:, 0, None] ** ex[:, 0] * z[:, 1, None] ** ex[:, 1]
    a = np.linalg.lstsq(vand, u[order[0]], rcond=None)[0]
    lap = 2.0 * (a[3] + a[5]) / s**2  # x² and y² are monomials 3 and 5
    return a[0], lap


@pytest.mark.parametrize("preset", ["lsq", "lsq4", "lsq6"])
def test_per_particle_row_is_laplacian_of_the_fit(preset):
    """docs/method/kernels.md: with one fit P per particle and a rule exact for w·P, row i of
    Δ_h applied to any data u is ΔP(x_i) for the anchored rule ``lsqpa``, and
    ΔP(x_i) + (P(x_i) − u_i) Σ_j w_ij for ``lsqp`` (the fit's residual at x_i times the
    weight sum). Checked on random data (no polynomial anywhere) to 1e-10 of the row's
    size, through the stencil's own rows, for the three kernels; the per-node rule (lsq)
    has neither property (the check can fail)."""
    from sphpetsc.discretisation.kernels import node_weights

    base = get_scheme(preset)
    p = _particles("halton", 900)
    u = np.random.default_rng(1).standard_normal(len(p.points))
    rule = circle_rule(base.quadrature)
    off = rule.radii > 0
    wsum = node_weights(base.kernel, rule.weights[off], rule.radii[off]).sum()
    assert abs(wsum) > 1.0  # the two identities differ
    for interpolation in ("lsqpa", "lsqp", "lsq"):
        scheme = replace(base, interpolation=interpolation)
        _, lr = _rows(p, scheme, None, row_scaling="none")
        # rows whose stencil holds no boundary particle (those went to the rhs)
        far = np.flatnonzero(DOM.distance(p.points[lr.rows]) > lr.reach)[:40]
        assert len(far) >= 10
        mat = lr.to_scipy(len(p.points))[far]
        row = -(mat @ u)
        lap = np.empty(len(far))
        resid = np.empty(len(far))
        for t, r in enumerate(far):
            i = lr.rows[r]
            val, lap[t] = _fitted_polynomial(p, p.points[i], u, base.degree, base.neighbours)
            resid[t] = (val - u[i]) * wsum / lr.h[r] ** 2
        size = abs(mat).sum(axis=1).A[:, 0] * np.abs(u).max()
        dev_a = np.abs(row - lap).max() / size.max()
        dev_p = np.abs(row - lap - resid).max() / size.max()
        if interpolation == "lsqpa":
            assert dev_a < 1e-10, dev_a
        elif interpolation == "lsqp":
            assert dev_p < 1e-10 < dev_a, (dev_p, dev_a)
        else:
            assert min(dev_a, dev_p) > 1e-6


@pytest.mark.parametrize("backend", ["numpy", "numba"])
def test_per_particle_reach_and_coverage(backend):
    """lsqp: a query's answer depends only on the particles within its reach (dropping
    the rest changes nothing); a centre whose k nearest do not reach its farthest node is
    widened until they do, and without widening that is one clear error."""
    from sphpetsc.fit.interpolation import make_interpolator

    p = _particles("jitter", 600)
    centres, q, valid = _stencil_queries(p, 21)
    itp = make_interpolator("lsqp", p.points, p.ids, p.spacing, 5, 30, backend=backend)
    for i in range(100, 105):
        # the 30 nearest of the centre and every particle tied with the 30th
        _, d2k = _brute(p.points, p.ids, centres[i:i + 1], 30)
        keep = np.flatnonzero(np.sum((p.points - centres[i]) ** 2, axis=1) <= d2k[0])
        sub = make_interpolator("lsqp", p.points[keep], p.ids[keep], p.spacing, 5, 30,
                                backend=backend)
        a = sub.around(centres[i:i + 1], q[i:i + 1], valid[i:i + 1])
        b = itp.around(centres[i:i + 1], q[i:i + 1], valid[i:i + 1])
        assert np.array_equal(keep[a.indices], b.indices)
        np.testing.assert_allclose(a.coefficients, b.coefficients, rtol=0, atol=1e-12)
        # the reported reach covers that disk: d_k + |q − x_i|
        dq = np.hypot(*(q[i][valid[i]] - centres[i]).T)
        np.testing.assert_allclose(b.reach, np.sqrt(d2k[0]) + dq, rtol=1e-14)
    # nodes at 4 spacings: the 30 nearest (d_30 ≈ 3.1 dx) do not reach them
    far = centres[200:201, None, :] + 4.0 * p.spacing * np.array([[[1.0, 0.0], [0.0, -1.0]]])
    wide = itp.around(centres[200:201], far)
    assert wide.indices.shape[1] > 30
    d = np.hypot(*(p.points[wide.indices[0]] - centres[200]).T)
    assert d.max() >= 4.0 * p.spacing
    cls = type(itp)
    strict = cls(p.points, p.ids, 5, 30, widen=False)
    with pytest.raises(ValueError, match=r"^lsqp interpolation: the 30 particles nearest to "
                       r"\(.*\) do not reach its farthest quadrature point"):
        strict.around(centres[200:201], far)




@pytest.mark.mpi
def test_per_particle_rules_rank_invariant(tmp_path):
    """lsqp and lsqpa through the MPI pipeline: 1, 2 and 3 ranks agree to 1e-10 (the
    reach d_k + |q − x_i| sizes the halo; on a grid some centres widen). MUMPS, not the
    default GMRES + BoomerAMG: lsqpa's (GMLS) matrices with lsq4's settings make AMG
    stagnate (DIVERGED_BREAKDOWN at 700 Halton particles, measured; lsqp converges in
    22–28 iterations like lsq4)."""
    from conftest import run_mpi_json

    res = {}
    for n in (1, 2, 3):
        path = tmp_path / f"ranks{n}.json"
        assert run_mpi_json(n, "per_particle_ranks", path, timeout=300)[0] == 4
        res[n] = json.loads(path.read_text())
    for case, (u1, d1) in res[1].items():
        for n in (2, 3):
            u, d = res[n][case]
            assert np.abs(np.array(u) - np.array(u1)).max() < 1e-10, (case, n)
            assert d == pytest.approx(d1, rel=1e-8)
        # a real solve at 700 particles, about 3x the measured δ: lsqp 3.7e-4 (Halton) and
        # 2.9e-4 (grid), lsqpa (GMLS weights) 2.5e-3 and 2.5e-3 (Halton: 4.0e-3 at fb10e71)
        bound = {"halton:lsqp": 1.1e-3, "grid:lsqp": 9e-4, "halton:lsqpa": 7.5e-3,
                 "grid:lsqpa": 7.5e-3}[case]
        assert d1 < bound, (case, d1)
