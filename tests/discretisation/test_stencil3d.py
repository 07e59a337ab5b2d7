"""The 3D rows of the product's stencil (issue #20): the scheme taken in the domain's
dimension gives the ball rule, the 3D kernel and the 3D fit, and the default and ``lsq``
converge on Halton particles in the cube, the ball, the shell and an STL surface (read
through ``--domain mesh:FILE.stl``), at the orders the issue asks: ≥ 3.8 and ≥ 1.8."""

import numpy as np
import pytest
import scipy.sparse.linalg as sla

from sphpetsc.discretisation.schemes import get_scheme
from sphpetsc.discretisation.stencil import assemble_rows
from sphpetsc.geometry.specs import domain_from_spec
from sphpetsc.particles.layouts import generate
from sphpetsc.problems.expressions import problem_from_strings

_EXACT = "exp(x)*sin(y)*cos(z) + x*y*z"


def _delta(dom, n: int, scheme: str) -> float:
    p = generate(dom, n, "halton", seed=1)
    pr = problem_from_strings(exact=_EXACT)
    rows = np.flatnonzero(~p.boundary)
    out = assemble_rows(p.points, p.boundary, p.ids, rows, dom, pr, get_scheme(scheme),
                        p.spacing)
    u = sla.spsolve(out.to_scipy(len(p.points))[:, rows].tocsc(), out.rhs)
    ex = pr.exact_values(p.points[rows])
    return float(np.abs(u - ex).max() / np.abs(ex).max())


def _orders(dom, counts, scheme):
    d = np.array([_delta(dom, n, scheme) for n in counts])
    dx = np.array(counts, dtype=float) ** (-1.0 / 3.0)
    return d, np.log(d[:-1] / d[1:]) / np.log(dx[:-1] / dx[1:])


@pytest.fixture(scope="module")
def torus_stl(tmp_path_factory):
    import meshio

    from sphpetsc.geometry.surface import torus

    v, f = torus(1.0, 0.35, 100, 30)
    path = tmp_path_factory.mktemp("stl") / "torus.stl"
    meshio.write(path, meshio.Mesh(v, [("triangle", f)]))
    return f"mesh:{path}"


def test_the_scheme_follows_the_domain():
    s = get_scheme().in_dimension(3)
    xi, w = s.row_nodes()
    assert s.rule.n == 77 and xi.shape == (76, 3) and s.neighbours == 85
    assert w.sum() == pytest.approx(21.6, abs=1e-12)  # W of corrected4 in 3D, no centre
    assert get_scheme("lsq").in_dimension(3).row_nodes()[1].shape == (14,)
    with pytest.raises(ValueError, match="no 3D form"):
        get_scheme("lsq6").in_dimension(3)
    assert get_scheme().in_dimension(2) is get_scheme()


@pytest.mark.parametrize("spec", ["box:0,0,0,1,1,1", "ball:0,0,0,1"])
def test_default_is_fourth_order_or_better(spec):
    d, orders = _orders(domain_from_spec(spec), (1000, 2500, 6000), "lsq4p")
    assert orders.min() >= 3.8, (d, orders)


@pytest.mark.parametrize("spec", ["box:0,0,0,1,1,1", "ball:0,0,0,1", "shell:0,0,0,0.5,1"])
def test_lsq_is_second_order(spec):
    d, orders = _orders(domain_from_spec(spec), (1500, 4000, 10000), "lsq")
    assert orders.min() >= 1.8, (d, orders)


@pytest.mark.slow
def test_default_on_the_shell_and_an_stl_surface(torus_stl):
    for spec in ("shell:0,0,0,0.5,1", torus_stl):
        d, orders = _orders(domain_from_spec(spec), (1500, 3500, 8000), "lsq4p")
        assert orders.min() >= 3.8, (spec, d, orders)


def _poly5(x, y, z):
    return x**5 - 2 * x * y**2 * z**2 + z**3 * y - 3 * x * y + y**4 * z + 1.0


def _lap_poly5(x, y, z):
    return 20 * x**3 - 4 * x * z**2 - 4 * x * y**2 + 6 * z * y + 12 * y**2 * z


def _poly3(x, y, z):
    return x**3 - 2 * x * y * z + z**2 + 1.0


def _lap_poly3(x, y, z):
    return 6 * x + 2.0


def test_the_default_row_is_the_fit_laplacian_plus_its_weighted_residual():
    """Issue #20's finding: the 3D default row is Δp_i(x_i) + (W/h²)(p_i(x_i) − u_i), p_i the
    quintic fitted to the particle's 85 nearest and W = 21.6 the weight sum of the
    off-centre nodes (checked against a direct least-squares fit, on random data, at the
    rows whose nodes all lie inside D)."""
    from dataclasses import replace

    from scipy.spatial import cKDTree

    from sphpetsc.fit import monomials
    from sphpetsc.geometry.solids import Box
    from sphpetsc.problems.problem import Problem

    dom = Box()
    p = generate(dom, 700, "halton", seed=2)
    data = np.where(p.boundary, 0.0, np.random.default_rng(0).normal(size=len(p.points)))
    zero = Problem(f=lambda x, y, z: 0 * x, g=lambda x, y, z: 0 * x)
    sch = replace(get_scheme().in_dimension(3), lebesgue=float("inf"))  # no refits
    rows = np.flatnonzero(~p.boundary)
    out = assemble_rows(p.points, p.boundary, p.ids, rows, dom, zero, sch, p.spacing)
    lap_h = -(out.to_scipy(len(p.points))[:, rows] @ data[rows] - out.rhs) / out.scale
    _, w = sch.row_nodes()
    assert w.sum() == pytest.approx(21.6, abs=1e-12)
    deep = np.flatnonzero(dom.distance(p.points[rows]) > 1.001 * out.h * sch.rule.rho_max)
    assert len(deep) > 50
    tree = cKDTree(p.points)
    e = monomials.exponents(5, 3)
    for i in deep[::5]:
        x = p.points[rows[i]]
        _, nb = tree.query(x, k=sch.neighbours)
        s = np.linalg.norm(p.points[nb] - x, axis=1).max()
        vand = np.prod(((p.points[nb] - x) / s)[:, None, :] ** e[None], axis=2)
        a = np.linalg.lstsq(vand, data[nb], rcond=None)[0]
        lap = sum(2 * a[monomials.index_of(2 * np.eye(3, dtype=int)[k], 5)] for k in range(3))
        expect = lap / s**2 + w.sum() / out.h[i] ** 2 * (a[0] - data[rows[i]])
        assert abs(lap_h[i] - expect) < 1e-8 * (abs(expect) + 1.0 / out.h[i] ** 2)


@pytest.mark.parametrize("scheme", ["lsq4p", "lsq"])
@pytest.mark.parametrize("spec", ["box:0,0,0,1,1,1", "ball:0,0,0,1", "shell:0,0,0,0.5,1"])
def test_polynomials_of_the_fit_degree_are_solved_exactly(scheme, spec):
    from sphpetsc.discretisation.serial import solve_serial
    from sphpetsc.problems.problem import Problem

    u, lap = (_poly5, _lap_poly5) if scheme == "lsq4p" else (_poly3, _lap_poly3)
    dom = domain_from_spec(spec)
    p = generate(dom, 700 if scheme == "lsq4p" else 400, "halton", seed=1)
    sol = solve_serial(p, Problem.from_solution(u, lap), get_scheme(scheme), workers=1)
    assert sol.delta < 1e-10, sol.delta
