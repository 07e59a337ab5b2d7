"""Rows of −Δ_h (sphpetsc.discretisation.stencil): the sign, linear exactness through the solve, the
singular paper rule, and the halo property (rows from a subset within reach are the same)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.spatial import cKDTree

from sphpetsc import (
    Annulus,
    Disk,
    LShape,
    Problem,
    Rectangle,
    UnitSquare,
    assemble_rows,
    circle_rule,
    generate,
    get_problem,
    get_scheme,
    solve_serial,
)
from sphpetsc.discretisation.circle_rules import RULES
from sphpetsc.discretisation.schemes import PRESETS_3D
from sphpetsc.discretisation.stencil import smoothing_lengths
from sphpetsc.fit.interpolation import (
    make_interpolator,
)
from sphpetsc.geometry.solids import Ball

DOM = UnitSquare()


def _quadratic(x, y):
    return x**2 + y**2


def _const4(x, y):
    return np.full_like(np.asarray(x, dtype=float), 4.0)


def _minus4(x, y):
    return np.full_like(np.asarray(x, dtype=float), -4.0)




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
    sol = solve_serial(p, get_problem("u1"), get_scheme(scheme))
    assert sol.delta <= 1e-10
    assert len(sol.u) == p.n_interior
    assert np.max(np.abs(sol.u - (sol.points[:, 0] + sol.points[:, 1]))) <= 2e-10


def test_linear_solution_on_rectangle():
    dom = Rectangle(-1.0, 2.0, 3.0, 3.5)
    p = generate(dom, 600, "halton", seed=1)
    sol = solve_serial(p, get_problem("u1"), get_scheme("lsq"))
    assert sol.delta <= 1e-10
    sol = solve_serial(generate(dom, 600, "jitter", seed=1), get_problem("u1"),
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
    sch = get_scheme(scheme)
    # a row's h under lsq's banded rule depends on the local spacing within ~12 spacings
    # (whether h_i is the global h or not): a real subset takes more particles
    p = generate(DOM, 900 if sch.smoothing == "global" else 6000, layout, seed=2)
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




@pytest.mark.parametrize("grow", [0, 3, 12])
@pytest.mark.parametrize("picks", [[0], [2, 3, 9], [0, 17, 39], list(range(0, 40, 3))])
def test_replace_rows_in_place_equals_the_copy(picks, grow, monkeypatch):
    """The in-place splice (runs moved inside base's arrays, chunk by chunk, left before
    right) gives the copy's rows exactly, whether the new rows are shorter or longer, and
    hands back base itself; chunks of 3 entries make the moves overlap."""
    from sphpetsc.discretisation import stencil

    monkeypatch.setattr(stencil, "_MOVE_CHUNK", 3)
    rng = np.random.default_rng(len(picks) + grow)

    def rows(m, lo, hi):
        counts = rng.integers(lo, hi, size=m)
        indptr = np.r_[0, np.cumsum(counts)]
        nnz = int(indptr[-1])
        return stencil.LocalRows(np.arange(m), indptr,
                                 rng.integers(0, 99, nnz).astype(np.int32),
                                 rng.normal(size=nnz), rng.normal(size=m), rng.random(m),
                                 rng.random(m), rng.random(m),
                                 quality=(rng.random(m), rng.random(m)))

    base, sub = rows(40, 2, 9), rows(len(picks), 0, 2 + grow)
    pos = np.array(picks)
    want = stencil.replace_rows(base, pos, sub)
    copy = stencil.LocalRows(base.rows, base.indptr.copy(), base.indices.copy(),
                             base.data.copy(), base.rhs.copy(), base.h.copy(),
                             base.reach.copy(), base.scale.copy(),
                             quality=tuple(a.copy() for a in base.quality))
    got = stencil.replace_rows(copy, pos, sub, in_place=True)
    assert got is copy
    for name in ("indptr", "indices", "data", "rhs", "h", "reach", "scale"):
        np.testing.assert_array_equal(getattr(got, name), getattr(want, name), err_msg=name)
    for a, b in zip(got.quality, want.quality):
        np.testing.assert_array_equal(a, b)


def _plate():
    from sphpetsc.geometry.polygon import Polygon

    square = [(0, 0), (2, 0), (2, 1), (0, 1)]
    hole = [(0.5, 0.3), (0.5, 0.7), (0.9, 0.7), (0.9, 0.3)]
    return Polygon(square, holes=[hole])


@pytest.mark.parametrize("make", [UnitSquare, lambda: Disk(0.5, 0.5, 0.5),
                                  lambda: Annulus(0.0, 0.0, 0.3, 1.0), LShape, _plate, Ball])
@pytest.mark.parametrize("outside_ok", [False, True])
def test_nodes_on_the_boundary_are_found_from_the_near_rows_alone(make, outside_ok):
    """The stencil evaluates the distance only at the nodes of rows within h_i·ρ of ∂D:
    the same mask as at every node, on particles up to ∂D and smoothing lengths that put
    nodes on it (h_i = dist/ρ, the shrink rule) and past it (the floor rule)."""
    from sphpetsc.discretisation import stencil

    dom = make()
    dim = getattr(dom, "dim", 2)
    sch = PRESETS_3D["lsq4p"] if dim == 3 else get_scheme("lsq4p")
    xi, _ = sch.row_nodes()
    rho = float(np.sqrt((xi**2).sum(axis=1)).max())
    p = generate(dom, 3000, "halton")
    x = p.points[~p.boundary]
    dist = dom.distance(x)
    rng = np.random.default_rng(3)
    pick = rng.random(len(x))
    h = np.select([pick < 0.3, pick < 0.6], [dist / rho, rng.uniform(0.5, 3.0, len(x)) * dist],
                  0.02 * dist / rho)  # on ∂D, across it, well inside
    h = np.maximum(h, 1e-6)
    q = x[:, None, :] + h[:, None, None] * xi[None, :, :]
    dq = dom.distance(q.reshape(-1, dim))
    want = ((np.abs(dq) if outside_ok else dq) <= 1e-9 * np.repeat(h, len(xi))
            ).reshape(len(x), len(xi))
    reach = stencil._node_reach(xi)
    assert rho < reach < 1.001 * rho
    got = stencil._nodes_on_boundary(dom, q, dist, h, reach, outside_ok)
    assert np.array_equal(got, want)
    assert (dq < 0).any() and (want.any() or outside_ok)  # nodes across ∂D and on it
    assert (dist > reach * h).sum() > 0.3 * len(x)  # rows skipped
