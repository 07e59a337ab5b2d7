"""The numerical core: sign of the operator, linear exactness, interpolators, the halo
property (subset invariance), particles and problems."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.spatial import cKDTree

from sphpetsc import (
    PAPER_SOLUTIONS,
    Problem,
    Rectangle,
    UnitSquare,
    assemble_rows,
    circle_rule,
    from_arrays,
    generate,
    get_problem,
    get_scheme,
    solve_serial,
)
from sphpetsc.interpolation import (
    DelaunayInterpolator,
    LeastSquaresInterpolator,
    Nearest3Interpolator,
    make_interpolator,
)
from sphpetsc.quadrature import RULES
from sphpetsc.stencil import smoothing_lengths

DOM = UnitSquare()


def _quadratic(x, y):
    return x**2 + y**2


def _const4(x, y):
    return np.full_like(np.asarray(x, dtype=float), 4.0)


def _minus4(x, y):
    return np.full_like(np.asarray(x, dtype=float), -4.0)


def _at(fun, pts):
    """fun at points of shape (..., 2)."""
    return fun(pts[..., 0], pts[..., 1])


# ------------------------------------------------------------------------- the sign


@pytest.mark.parametrize("n", RULES)
@pytest.mark.parametrize("center", [(0.0, 0.0), (0.3, -0.8), (5.0, 2.0)])
@pytest.mark.parametrize("h", [1e-3, 0.05, 0.7, 3.0])
def test_discrete_laplacian_of_quadratic_is_plus_four(n, center, h):
    # Σ_j w_ij (u(x_ij) − u_i), w_ij = 24 B_j (1 − ρ_j²)/h², u = x² + y²: Δu = +4
    rule = circle_rule(n)
    xi = rule.points
    w = 24.0 * rule.weights * (1.0 - rule.radii**2) / h**2
    cx, cy = center
    vals = _quadratic(cx + h * xi[:, 0], cy + h * xi[:, 1]) - _quadratic(cx, cy)
    lap = float(np.dot(w, vals))
    assert lap == pytest.approx(4.0, rel=1e-11, abs=1e-11 * (cx**2 + cy**2 + 1) / h**2)
    # and a general quadratic a x² + b xy + c y² + linear: Δ = 2a + 2c
    a, b, c = 1.7, -2.3, 0.4
    u = lambda x, y: a * x**2 + b * x * y + c * y**2 + 3 * x - y + 2  # noqa: E731
    vals = u(cx + h * xi[:, 0], cy + h * xi[:, 1]) - u(cx, cy)
    lap = float(np.dot(w, vals))
    assert lap == pytest.approx(2 * a + 2 * c, rel=1e-9, abs=1e-9 * (cx**2 + cy**2 + 10) / h**2)


@pytest.mark.parametrize("layout", ["halton", "jitter", "grid"])
@pytest.mark.parametrize(
    "overrides",
    [{}, {"degree": 2, "neighbours": 12}, {"quadrature": 21}],
    ids=["lsq3-q7", "lsq2-q7", "lsq3-q21"],
)
def test_assembled_rows_have_the_right_sign(layout, overrides):
    """A = −Δ_h, b = −f + boundary terms (row_scaling='none'): with lsq (exact for
    quadratics) and the quadrature exact for degree ≥ 4, A u_exact − b = f − Δu exactly:
    0 for f = Δu = 4, and −8 for the paper's printed sign (f = −4)."""
    p = generate(DOM, 400, layout, seed=3)
    rows = np.flatnonzero(~p.boundary)
    scheme = get_scheme("lsq", **overrides)
    uex = _quadratic(*p.points.T)
    right = Problem.from_solution(_quadratic, _const4, "q")
    wrong = Problem(f=_minus4, g=_quadratic, exact=_quadratic)  # the paper's printed sign

    lr = assemble_rows(p.points, p.boundary, p.ids, rows, DOM, right, scheme, p.spacing,
                       row_scaling="none")
    mat = lr.to_scipy(len(p))
    res = mat @ uex - lr.rhs
    scale = abs(mat) @ np.abs(uex) + np.abs(lr.rhs)
    assert np.all(np.abs(res) <= 1e-12 * scale), np.max(np.abs(res) / scale)
    # A u_exact − (boundary terms) = −Δ_h u = −4 in every row
    lap = -(mat @ uex - (lr.rhs + right.rhs(p.points[rows])))
    assert np.allclose(lap, 4.0, rtol=0, atol=1e-12 * scale.max())
    # the diagonal is positive (−Δ, the form AMG expects)
    assert np.all(mat[np.arange(len(rows)), rows] > 0)

    lw = assemble_rows(p.points, p.boundary, p.ids, rows, DOM, wrong, scheme, p.spacing,
                       row_scaling="none")
    res_w = lw.to_scipy(len(p)) @ uex - lw.rhs
    assert np.allclose(res_w, -8.0, rtol=0, atol=1e-12 * scale.max())
    assert np.min(np.abs(res_w)) > 7.9

    # default (unit) row scaling: the same equations, row i multiplied by scale_i
    lu = assemble_rows(p.points, p.boundary, p.ids, rows, DOM, wrong, scheme, p.spacing)
    res_u = lu.to_scipy(len(p)) @ uex - lu.rhs
    assert np.allclose(res_u / lu.scale, -8.0, rtol=0, atol=1e-12 * scale.max())


def test_row_scaling_is_one_over_weight_sum():
    p = generate(DOM, 300, "halton", seed=6)
    rows = np.flatnonzero(~p.boundary)
    for name in ("paper", "robust", "lsq"):
        sch = get_scheme(name)
        args = (p.points, p.boundary, p.ids, rows, DOM, get_problem("u4"), sch, p.spacing)
        plain = assemble_rows(*args, row_scaling="none")
        unit = assemble_rows(*args)
        rule = circle_rule(sch.quadrature)
        # Σ_j w_ij over the off-centre nodes (the centre adds nothing to the row)
        wsum = 24.0 * np.sum(rule.weights[1:] * (1 - rule.radii[1:] ** 2)) / plain.h**2
        assert np.allclose(unit.scale, 1.0 / wsum, rtol=1e-14)
        assert np.allclose(plain.scale, 1.0, rtol=0)
        a = unit.to_scipy(len(p))
        b = (sp.diags(unit.scale) @ plain.to_scipy(len(p))).tocsr()
        assert abs(a - b).max() <= 1e-13 * abs(b).max()
        assert np.allclose(unit.rhs, unit.scale * plain.rhs, rtol=1e-13, atol=0)
        # with Delaunay (c ≥ 0) the unit-scaled diagonal lies in (0, 1]
        if name == "robust":
            d = a[np.arange(len(rows)), rows].A1
            assert np.all(d > 0) and np.all(d <= 1 + 1e-12)
    with pytest.raises(ValueError, match="row_scaling"):
        assemble_rows(*args, row_scaling="jacobi")


def test_assembled_operator_structure_robust():
    """Delaunay (nonnegative barycentric weights): positive diagonal, nonpositive
    off-diagonal entries, row sums ≥ 0 (−A is an M-matrix, as METHOD.md says)."""
    p = generate(DOM, 400, "halton", seed=2)
    rows = np.flatnonzero(~p.boundary)
    lr = assemble_rows(p.points, p.boundary, p.ids, rows, DOM, get_problem("u2"),
                       get_scheme("robust"), p.spacing)
    mat = lr.to_scipy(len(p))[:, rows].tocsr()
    diag = mat.diagonal()
    assert np.all(diag > 0)
    off = (mat - sp.diags(diag)).tocsr()
    assert off.data.max() <= 1e-9 * diag.max()
    assert np.all(np.asarray(mat.sum(axis=1)).ravel() >= -1e-9 * diag)


# ------------------------------------------------------------------------- u1 exact


@pytest.mark.parametrize(
    "scheme,layout",
    [(s, lay) for s in ("paper", "robust", "lsq") for lay in ("grid", "jitter")]
    + [("robust", "halton"), ("lsq", "halton")],
)
@pytest.mark.parametrize("n", [100, 900])
def test_linear_solution_reproduced(scheme, layout, n):
    p = generate(DOM, n, layout, seed=5)
    sol = solve_serial(p, DOM, get_problem("u1"), get_scheme(scheme))
    assert sol.delta <= 1e-10
    assert len(sol.u) == p.n_interior
    assert np.max(np.abs(sol.u - (sol.points[:, 0] + sol.points[:, 1]))) <= 2e-10


def test_linear_solution_on_rectangle():
    dom = Rectangle(-1.0, 2.0, 3.0, 3.5)
    p = generate(dom, 600, "halton", seed=1)
    sol = solve_serial(p, dom, get_problem("u1"), get_scheme("lsq"))
    assert sol.delta <= 1e-10
    sol = solve_serial(generate(dom, 600, "jitter", seed=1), dom, get_problem("u1"),
                       get_scheme("robust"))
    assert sol.delta <= 1e-10


def test_paper_rule_on_halton_is_singular():
    """The paper's three nearest particles extrapolate on Halton nodes (negative
    coefficients, |c| up to ~175 measured at 1600 nodes); Delaunay never does.

    Worse: a particle close to ∂D gets a tiny h_i (shrink rule), all its quadrature points
    then share the same three nearest particles, one of them the particle itself, and its
    row vanishes (linear interpolation on one triangle, annihilated by the symmetric rule):
    the matrix is singular to round-off (we measured cond ≈ 5e17 at 1600 particles and
    1e17 at 100).
    """
    p = generate(DOM, 1600, "halton", seed=0)
    rule = circle_rule(21)
    rows = np.flatnonzero(~p.boundary)
    h = smoothing_lengths(p.points[rows], DOM, 2 * p.spacing, rule.rho_max)
    q = (p.points[rows][:, None, :] + h[:, None, None] * rule.points[None, 1:]).reshape(-1, 2)
    q = q[DOM.distance(q) > 1e-9 * p.spacing]
    near = make_interpolator("nearest3", p.points, p.ids, p.spacing)(q)
    dela = make_interpolator("delaunay", p.points, p.ids, p.spacing)(q)
    neg = np.mean(near.coefficients.min(axis=1) < -1e-9)
    assert neg > 0.2  # measured 0.59
    assert near.coefficients.min() < -10.0  # measured −175
    assert dela.coefficients.min() >= -1e-9
    assert np.allclose(dela.coefficients.sum(axis=1), 1.0, atol=1e-12)

    # vanishing rows of the paper scheme (100 Halton particles: 4 rows with ‖A_i‖₁ h_i² ~ 1e-15)
    p = generate(DOM, 100, "halton", seed=0)
    rows = np.flatnonzero(~p.boundary)
    for name, expect_zero in (("paper", True), ("robust", False)):
        lr = assemble_rows(p.points, p.boundary, p.ids, rows, DOM, get_problem("u1"),
                           get_scheme(name), p.spacing, row_scaling="none")
        mat = lr.to_scipy(len(p))
        rowsum = np.asarray(abs(mat).sum(axis=1)).ravel() * lr.h**2
        if expect_zero:
            assert np.sum(rowsum < 1e-10) >= 1
        else:
            assert rowsum.min() > 0.5  # measured 2.08


# ------------------------------------------------------------------------- nearest3


def _stretched_lattice():
    # spacing 1 in x, 3 in y: the three nearest to (1, 0.1) are (1,0), (0,0), (2,0)
    xs, ys = np.meshgrid(np.arange(5.0), 3.0 * np.arange(3.0))
    pts = np.column_stack([xs.ravel(), ys.ravel()])
    return pts, np.arange(len(pts), dtype=np.int64)


def test_nearest3_replaces_collinear_third():
    pts, ids = _stretched_lattice()
    q = np.array([[1.0, 0.1], [2.0, 0.2], [3.0, 2.9]])
    # the three nearest are collinear for each query
    d = np.linalg.norm(pts[None] - q[:, None], axis=2)
    three = np.argsort(d, axis=1)[:, :3]
    tri = pts[three]
    area = np.abs(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]))
    assert np.allclose(area, 0.0)
    itp = Nearest3Interpolator(pts, ids)(q)
    tri = pts[itp.indices]
    area = np.abs(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]))
    assert np.all(area > 1.0)  # non-degenerate triangle
    assert np.all(np.isfinite(itp.coefficients))
    assert np.allclose(itp.coefficients.sum(axis=1), 1.0, atol=1e-14)
    for lin in (lambda x, y: x, lambda x, y: y, lambda x, y: 2.5 * x - 0.7 * y + 1.1):
        got = np.sum(itp.coefficients * _at(lin, pts[itp.indices]), axis=1)
        assert np.allclose(got, lin(*q.T), rtol=0, atol=1e-12)
    # the first two are the two nearest particles: (1,0) and then (0,0) or (2,0)
    assert tuple(pts[itp.indices[0, 0]]) == (1.0, 0.0)
    assert pts[itp.indices[0, 1]][1] == 0.0
    assert pts[itp.indices[0, 2]][1] == 3.0


def test_nearest3_all_collinear_raises():
    pts = np.column_stack([np.arange(12.0), np.zeros(12)])
    itp = Nearest3Interpolator(pts, np.arange(12))
    with pytest.raises(ValueError, match="collinear"):
        itp(np.array([[4.5, 0.1]]))
    # a ninth particle off the line beyond the 8 nearest does not help either
    pts2 = np.vstack([pts, [[4.5, 50.0]]])
    with pytest.raises(ValueError, match="collinear"):
        Nearest3Interpolator(pts2, np.arange(13))(np.array([[4.5, 0.1]]))


def test_nearest3_is_papers_rule_when_not_collinear():
    rng = np.random.default_rng(4)
    pts = rng.random((60, 2))
    q = rng.random((30, 2))
    itp = Nearest3Interpolator(pts, np.arange(60))(q)
    d = np.linalg.norm(pts[None] - q[:, None], axis=2)
    three = np.sort(np.argsort(d, axis=1)[:, :3], axis=1)
    assert np.array_equal(np.sort(itp.indices, axis=1), three)


# ------------------------------------------------------------------------- interpolators


def _interpolators(points, ids, spacing):
    return {
        "nearest3": Nearest3Interpolator(points, ids),
        "delaunay": DelaunayInterpolator(points, ids, spacing),
        "lsq2": LeastSquaresInterpolator(points, ids, degree=2, k=12),
        "lsq3": LeastSquaresInterpolator(points, ids, degree=3, k=20),
    }


@pytest.fixture(scope="module", params=["halton", "grid", "jitter"])
def particle_set(request):
    return generate(DOM, 400, request.param, seed=7)


def _queries(seed, n=300):
    rng = np.random.default_rng(seed)
    return 0.005 + 0.99 * rng.random((n, 2))


@pytest.mark.parametrize("name", ["nearest3", "delaunay", "lsq2", "lsq3"])
def test_interpolators_reproduce_linear(particle_set, name):
    p = particle_set
    itp = _interpolators(p.points, p.ids, p.spacing)[name]
    q = _queries(1)
    res = itp(q)
    assert res.indices.shape == res.coefficients.shape
    assert res.indices.shape[0] == len(q)
    assert np.allclose(res.coefficients.sum(axis=1), 1.0, rtol=0, atol=1e-12)
    assert np.all(res.reach > 0)
    for lin in (lambda x, y: x, lambda x, y: y, lambda x, y: 3.0 * x - 2.0 * y + 0.5):
        got = np.sum(res.coefficients * _at(lin, p.points[res.indices]), axis=1)
        assert np.max(np.abs(got - lin(*q.T))) < 1e-12


def test_lsq_reproduces_quadratics_and_cubics(particle_set):
    p = particle_set
    q = _queries(2)
    cubic = lambda x, y: 1 + x - 2 * y + x * y + 3 * x**2 - y**3 + 2 * x**2 * y - x**3  # noqa: E731
    quad = lambda x, y: 1 + x - 2 * y + x * y + 3 * x**2 - y**2  # noqa: E731
    for deg, k, fun in ((2, 12, quad), (3, 20, cubic), (2, 20, quad)):
        res = LeastSquaresInterpolator(p.points, p.ids, degree=deg, k=k)(q)
        got = np.sum(res.coefficients * _at(fun, p.points[res.indices]), axis=1)
        assert np.max(np.abs(got - fun(*q.T))) < 1e-10, (deg, k)
    # degree 2 is not exact for a cubic (the test can fail)
    res = LeastSquaresInterpolator(p.points, p.ids, degree=2, k=12)(q)
    got = np.sum(res.coefficients * _at(cubic, p.points[res.indices]), axis=1)
    assert np.max(np.abs(got - cubic(*q.T))) > 1e-6


def test_delaunay_coefficients_barycentric(particle_set):
    p = particle_set
    q = _queries(3)
    res = DelaunayInterpolator(p.points, p.ids, p.spacing)(q)
    assert np.all(res.coefficients >= -1e-9)
    assert np.all(res.coefficients <= 1 + 1e-9)


def test_delaunay_outside_raises():
    p = generate(DOM, 100, "halton", seed=0)
    itp = DelaunayInterpolator(p.points, p.ids, p.spacing)
    with pytest.raises(ValueError, match="outside"):
        itp(np.array([[0.5, 0.5], [1.5, 0.5]]))


def _pairs(res, ids, k):
    return {int(ids[i]): float(c) for i, c in zip(res.indices[k], res.coefficients[k])}


def _same_pairs(a, b, tol=1e-12):
    keys = set(a) | set(b)
    return all(abs(a.get(key, 0.0) - b.get(key, 0.0)) <= tol for key in keys)


def _grid_ties_queries(p):
    """Query points where ties are common on a lattice: nodes, edge midpoints, cell
    centres (and a few random ones)."""
    nx = round(np.sqrt(p.n_interior))
    dx = 1.0 / (nx + 1)
    k = np.arange(2, nx - 1, 3)
    gx, gy = np.meshgrid(k * dx, k * dx)
    nodes = np.column_stack([gx.ravel(), gy.ravel()])
    half_x, half_y = np.array([dx / 2, 0.0]), np.array([0.0, dx / 2])
    return np.vstack([nodes, nodes + half_x, nodes + half_y, nodes + half_x + half_y,
                      _queries(9, 50)])


@pytest.mark.parametrize("layout", ["grid", "halton"])
@pytest.mark.parametrize("name", ["nearest3", "delaunay", "lsq2", "lsq3"])
def test_interpolation_independent_of_storage_order(layout, name):
    p = generate(DOM, 400, layout, seed=11)
    q = _grid_ties_queries(p) if layout == "grid" else _queries(4)
    perm = np.random.default_rng(0).permutation(len(p))
    a = _interpolators(p.points, p.ids, p.spacing)[name](q)
    b = _interpolators(p.points[perm], p.ids[perm], p.spacing)[name](q)
    ids_b = p.ids[perm]
    for k in range(len(q)):
        pa, pb = _pairs(a, p.ids, k), _pairs(b, ids_b, k)
        assert _same_pairs(pa, pb), (k, q[k], pa, pb)
    assert np.allclose(a.reach, b.reach, rtol=1e-12)


def test_storage_order_changes_result_without_ids():
    """Negative control: on a grid with ties the result depends on which particle gets
    which id, so the invariance test above is not vacuous."""
    p = generate(DOM, 400, "grid", seed=0)
    q = _grid_ties_queries(p)
    perm = np.random.default_rng(0).permutation(len(p))
    a = Nearest3Interpolator(p.points, p.ids)(q)
    b = Nearest3Interpolator(p.points[perm], p.ids)(q)  # ids not permuted with the points
    differ = sum(
        not _same_pairs({tuple(p.points[i]): c for i, c in zip(a.indices[k], a.coefficients[k])},
                        {tuple(p.points[perm][i]): c
                         for i, c in zip(b.indices[k], b.coefficients[k])})
        for k in range(len(q))
    )
    assert differ > 0


# ------------------------------------------------------------------------- subset invariance


def _row_dict(lr, ids):
    out = {}
    for r in range(len(lr.rows)):
        gi = int(ids[lr.rows[r]])
        for k in range(lr.indptr[r], lr.indptr[r + 1]):
            out[(gi, int(ids[lr.indices[k]]))] = float(lr.data[k])
    return out


def _chosen_rows(p):
    inner = np.flatnonzero(~p.boundary)
    pts = p.points[inner]
    rng = np.random.default_rng(1)
    corner = inner[np.hypot(pts[:, 0] - 0.02, pts[:, 1] - 0.02) < 0.12]
    edge = inner[(pts[:, 1] > 0.97) & (np.abs(pts[:, 0] - 0.5) < 0.1)]
    middle = inner[np.hypot(pts[:, 0] - 0.55, pts[:, 1] - 0.45) < 0.05]
    extra = rng.choice(inner, 5, replace=False)
    return np.unique(np.concatenate([corner, edge, middle, extra]))


def _subset_within_reach(p, rows, reach):
    tree = cKDTree(p.points)
    keep = set(rows.tolist())
    for r, rad in zip(rows, reach):
        keep.update(tree.query_ball_point(p.points[r], rad * (1 + 1e-12) + 1e-15))
    return np.array(sorted(keep))


def _compare(full, sub, ids_full, ids_sub):
    df, ds = _row_dict(full, ids_full), _row_dict(sub, ids_sub)
    assert set(df) == set(ds)
    scale = max(abs(v) for v in df.values())
    for key, val in df.items():
        assert abs(ds[key] - val) <= 1e-12 * max(abs(val), 1e-3 * scale), key
    order_f = np.argsort(ids_full[full.rows])
    order_s = np.argsort(ids_sub[sub.rows])
    rf, rs = full.rhs[order_f], sub.rhs[order_s]
    assert np.allclose(rs, rf, rtol=1e-12, atol=1e-12 * np.max(np.abs(rf)))
    assert np.allclose(sub.h[order_s], full.h[order_f], rtol=1e-15)


@pytest.mark.parametrize("layout", ["grid", "halton"])
@pytest.mark.parametrize("scheme", ["paper", "robust", "lsq"])
def test_rows_from_subset_within_reach_equal_full(layout, scheme):
    p = generate(DOM, 900, layout, seed=2)
    sch = get_scheme(scheme)
    prob = get_problem("u3")
    rows = _chosen_rows(p)
    full = assemble_rows(p.points, p.boundary, p.ids, rows, DOM, prob, sch, p.spacing)
    keep = _subset_within_reach(p, rows, full.reach)
    assert len(keep) < 0.6 * len(p)  # a real subset
    sub_p = p.take(keep)
    # the rows, as indices into the subset; shuffle the subset's storage order too
    perm = np.random.default_rng(3).permutation(len(keep))
    sub_p = sub_p.take(perm)
    pos = {int(g): k for k, g in enumerate(sub_p.ids)}
    sub_rows = np.array([pos[int(g)] for g in p.ids[rows]])
    sub = assemble_rows(sub_p.points, sub_p.boundary, sub_p.ids, sub_rows, DOM, prob, sch,
                        p.spacing)
    _compare(full, sub, p.ids, sub_p.ids)
    # the reach is itself reproduced (the parallel layer sizes its halo with it)
    assert np.allclose(sub.reach[np.argsort(sub_p.ids[sub.rows])],
                       full.reach[np.argsort(p.ids[full.rows])], rtol=1e-12)


@pytest.mark.parametrize("scheme", ["robust", "lsq"])
def test_subset_missing_a_used_particle_differs(scheme):
    """Negative control: drop one interior particle that a row uses; that row changes."""
    p = generate(DOM, 900, "halton", seed=2)
    sch = get_scheme(scheme)
    prob = get_problem("u3")
    rows = _chosen_rows(p)
    full = assemble_rows(p.points, p.boundary, p.ids, rows, DOM, prob, sch, p.spacing)
    keep = _subset_within_reach(p, rows, full.reach)
    used = set(full.indices.tolist()) - set(rows.tolist())
    drop = min(used)
    keep = keep[keep != drop]
    sub_p = p.take(keep)
    pos = {int(g): k for k, g in enumerate(sub_p.ids)}
    sub = assemble_rows(sub_p.points, sub_p.boundary, sub_p.ids,
                        np.array([pos[int(g)] for g in p.ids[rows]]), DOM, prob, sch, p.spacing)
    with pytest.raises(AssertionError):
        _compare(full, sub, p.ids, sub_p.ids)


# ------------------------------------------------------------------------- particles


@pytest.mark.parametrize("layout", ["grid", "jitter", "halton"])
def test_generate_deterministic(layout):
    a = generate(DOM, 500, layout, seed=4)
    b = generate(DOM, 500, layout, seed=4)
    assert np.array_equal(a.points, b.points)
    assert np.array_equal(a.ids, b.ids)
    assert np.array_equal(a.boundary, b.boundary)
    assert a.spacing == b.spacing


@pytest.mark.parametrize("layout", ["jitter", "halton"])
def test_generate_depends_on_seed(layout):
    a = generate(DOM, 500, layout, seed=4)
    b = generate(DOM, 500, layout, seed=5)
    assert a.points.shape == b.points.shape
    ia, ib = a.points[~a.boundary], b.points[~b.boundary]
    assert np.mean(np.any(ia != ib, axis=1)) > 0.9
    # the boundary particles do not depend on the seed
    assert np.array_equal(a.points[a.boundary], b.points[b.boundary])


def test_grid_does_not_depend_on_seed():
    a = generate(DOM, 500, "grid", seed=4)
    b = generate(DOM, 500, "grid", seed=5)
    assert np.array_equal(a.points, b.points)


@pytest.mark.parametrize("layout", ["grid", "jitter", "halton"])
@pytest.mark.parametrize("size", [2, 3, 7])
def test_generate_split_independent(layout, size):
    whole = generate(DOM, 1000, layout, seed=9)
    parts = [generate(DOM, 1000, layout, seed=9, part=(r, size)) for r in range(size)]
    ids = np.concatenate([q.ids for q in parts])
    assert len(ids) == len(whole)
    assert len(np.unique(ids)) == len(ids)
    pts = np.vstack([q.points for q in parts])
    bnd = np.concatenate([q.boundary for q in parts])
    order = np.argsort(ids)
    worder = np.argsort(whole.ids)
    assert np.array_equal(ids[order], whole.ids[worder])
    assert np.array_equal(pts[order], whole.points[worder])
    assert np.array_equal(bnd[order], whole.boundary[worder])
    for q in parts:
        assert q.n_interior == whole.n_interior
        assert q.n_boundary == whole.n_boundary
        assert q.spacing == whole.spacing


def test_jitter_split_across_random_blocks():
    # more than one block of jitter random numbers (2^16 ids), split mid-block
    n = 70_000
    whole = generate(DOM, n, "jitter", seed=1)
    parts = [generate(DOM, n, "jitter", seed=1, part=(r, 3)) for r in range(3)]
    pts = np.vstack([q.points for q in parts])
    ids = np.concatenate([q.ids for q in parts])
    order = np.argsort(ids)
    assert np.array_equal(pts[order], whole.points[np.argsort(whole.ids)])
    # the second block of offsets is not a copy of the first
    grid = generate(DOM, n, "grid")
    off = whole.points[~whole.boundary] - grid.points[~grid.boundary]
    blk = 1 << 16
    assert not np.allclose(off[:1000], off[blk:blk + 1000])


@pytest.mark.parametrize("layout", ["grid", "jitter", "halton"])
@pytest.mark.parametrize("dom", [UnitSquare(), Rectangle(-1.0, 0.5, 2.0, 1.5)],
                         ids=["square", "rect"])
def test_generate_geometry(layout, dom):
    p = generate(dom, 777, layout, seed=3)
    inner = p.points[~p.boundary]
    bnd = p.points[p.boundary]
    assert np.all(dom.distance(inner) > 0)
    assert np.all(np.abs(dom.distance(bnd)) <= 1e-12)
    assert len(inner) == p.n_interior
    assert len(bnd) == p.n_boundary
    # ids: interior 0..N-1, boundary N..N+Nb-1
    assert np.array_equal(p.ids[~p.boundary], np.arange(p.n_interior))
    assert np.array_equal(p.ids[p.boundary], p.n_interior + np.arange(p.n_boundary))
    # all four corners are boundary particles
    x0, y0, x1, y1 = dom.bounds
    for c in ((x0, y0), (x1, y0), (x1, y1), (x0, y1)):
        assert np.min(np.hypot(*(bnd - c).T)) < 1e-12
    # no duplicates
    assert len(cKDTree(p.points).query_pairs(1e-9)) == 0
    if layout == "halton":
        assert p.n_interior == 777
        assert p.spacing == pytest.approx(np.sqrt(dom.area / 777), rel=1e-14)
    else:
        from sphpetsc.particles import grid_shape

        nx, ny = grid_shape(dom, 777)
        assert p.n_interior == nx * ny
        assert abs(nx * ny - 777) <= max(nx, ny)


def test_grid_counts():
    p = generate(DOM, 1600, "grid")
    assert p.n_interior == 1600
    assert p.n_boundary == 4 * 41
    xs = np.unique(p.points[~p.boundary, 0])
    assert len(xs) == 40
    assert np.allclose(np.diff(xs), 1 / 41)
    assert p.spacing == pytest.approx(1 / 41)
    p = generate(DOM, 1000, "grid")
    assert p.n_interior == 32 * 31
    p = generate(Rectangle(0, 0, 4, 1), 400, "grid")
    assert p.n_interior == 40 * 10


def test_jitter_is_bounded_by_a_quarter_step():
    g = generate(DOM, 900, "grid")
    j = generate(DOM, 900, "jitter", seed=2)
    off = (j.points[~j.boundary] - g.points[~g.boundary]) / g.spacing
    assert np.all(np.abs(off) <= 0.25 + 1e-12)
    assert np.max(np.abs(off)) > 0.2
    assert np.array_equal(j.points[j.boundary], g.points[g.boundary])


def test_from_arrays_user_points():
    rng = np.random.default_rng(0)
    inner = 0.05 + 0.9 * rng.random((50, 2))
    p = from_arrays(DOM, inner)
    assert p.layout == "user"
    assert p.n_interior == 50
    assert np.array_equal(p.points[~p.boundary], inner)
    assert np.array_equal(p.ids[~p.boundary], np.arange(50))
    bnd = p.points[p.boundary]
    assert np.all(np.abs(DOM.distance(bnd)) <= 1e-12)
    assert p.spacing == pytest.approx(np.sqrt(1 / 50))
    assert p.n_boundary == len(bnd) > 0
    # explicit boundary and spacing
    b = DOM.boundary_points(0.1)
    p2 = from_arrays(DOM, inner, boundary=b, spacing=0.2)
    assert np.array_equal(p2.points[p2.boundary], b)
    assert p2.spacing == 0.2
    assert np.array_equal(p2.ids, np.arange(50 + len(b)))
    # a share of a distributed set
    p3 = from_arrays(DOM, inner[:10], boundary=b[:4], spacing=0.2, id_offset=(20, 3),
                     totals=(50, len(b)))
    assert np.array_equal(p3.ids[:10], 20 + np.arange(10))
    assert np.array_equal(p3.ids[10:], 50 + 3 + np.arange(4))
    # and it solves u1 exactly with user particles
    sol = solve_serial(p2, DOM, get_problem("u1"), get_scheme("lsq"))
    assert sol.delta < 1e-10


# ------------------------------------------------------------------------- problems


def _fd_laplacian(u, x, y, e=1e-3):
    def d2(f):
        return (-f(2) + 16 * f(1) - 30 * f(0) + 16 * f(-1) - f(-2)) / (12 * e * e)

    return d2(lambda k: u(x + k * e, y)) + d2(lambda k: u(x, y + k * e))


@pytest.mark.parametrize("name", ["u1", "u2", "u3", "u4"])
def test_problem_laplacians_match_finite_differences(name):
    prob = PAPER_SOLUTIONS[name]
    rng = np.random.default_rng(8)
    pts = rng.random((200, 2))
    x, y = pts.T
    fd = _fd_laplacian(prob.exact, x, y)
    assert np.max(np.abs(prob.rhs(pts) - fd)) < 1e-5
    # the boundary values are the solution
    assert np.array_equal(prob.boundary_values(pts), prob.exact_values(pts))


def test_problem_values():
    p = get_problem
    pt = np.array([[0.25, 0.5]])
    assert p("u1").exact_values(pt)[0] == pytest.approx(0.75)
    assert p("u2").exact_values(pt)[0] == pytest.approx(0.25**2 * 0.75**2 + 0.5**2 * 0.5**2)
    assert p("u3").exact_values(pt)[0] == pytest.approx(0.0, abs=1e-15)
    assert p("u3").rhs(np.array([[0.25, 0.25]]))[0] == pytest.approx(-8 * np.pi**2)
    assert p("u4").exact_values(pt)[0] == pytest.approx(np.exp(np.cos(5.75)))
    assert p("u2").rhs(np.array([[0.0, 0.0]]))[0] == pytest.approx(4.0)


def test_problem_non_finite_raises():
    prob = Problem(f=lambda x, y: 1 / (x - 0.5), g=lambda x, y: x)
    with pytest.raises(ValueError, match="not finite"):
        with np.errstate(divide="ignore"):
            prob.rhs(np.array([[0.5, 0.1]]))
