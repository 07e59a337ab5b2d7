"""Values at quadrature points (sphpetsc.fit.interpolation): nearest3, delaunay and lsq."""

from __future__ import annotations

import numpy as np
import pytest

from sphpetsc import (
    UnitSquare,
    generate,
)
from sphpetsc.fit.interpolation import (
    DelaunayInterpolator,
    LeastSquaresInterpolator,
    Nearest3Interpolator,
)

DOM = UnitSquare()








def _at(fun, pts):
    """fun at points of shape (..., 2)."""
    return fun(pts[..., 0], pts[..., 1])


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




# ------------------------------------------------------------------------- the protocol


@pytest.mark.parametrize("name", ["nearest3", "delaunay", "lsq", "lsqp", "lsqpa"])
@pytest.mark.parametrize("backend", ["numpy", "numba"])
def test_every_rule_meets_the_protocol(name, backend):
    """Each rule is an Interpolator: ``around`` of grouped queries equals the rule at the
    valid queries alone for the rules that do not share work by centre (the per-node and
    linear rules), and ``shared_rows`` / ``assemble_chunk`` say what the stencil may use."""
    from sphpetsc.fit.interpolation import make_interpolator
    from sphpetsc.fit.protocol import Interpolator

    p = generate(DOM, 300, "halton", seed=1)
    itp = make_interpolator(name, p.points, p.ids, p.spacing, backend=backend)
    assert isinstance(itp, Interpolator) and itp.name == name
    assert itp.shared_rows == (name in ("lsqp", "lsqpa"))
    assert (itp.assemble_chunk is not None) == (name in ("lsq", "lsqp") and backend == "numba")
    assert itp.search_seconds >= 0.0
    centres = p.points[~p.boundary][:20]
    q = centres[:, None, :] + 0.3 * p.spacing * np.array([[1.0, 0.0], [0.0, 1.0], [-1, 0]])
    valid = np.ones(q.shape[:2], dtype=bool)
    valid[::3, 1] = False
    got = itp.around(centres, q, valid)
    assert got.indices.shape[0] == valid.sum() == len(got.reach)
    if not itp.shared_rows:
        one = itp(q[valid])
        assert np.array_equal(got.indices, one.indices)
        assert np.allclose(got.coefficients, one.coefficients, rtol=0, atol=1e-13)
