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
