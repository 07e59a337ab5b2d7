"""3D exact solutions (sphpetsc.problems.solutions3d) and the 3D baselines FD7 and P1
(sphpetsc.discretisation.baselines3d): exactness where the method is exact, orders where
it is not."""

import numpy as np
import pytest
import scipy.sparse.linalg as sla

from sphpetsc.discretisation.baselines3d import fd7, p1, solve_baseline
from sphpetsc.geometry.solids import Ball, Box, Shell
from sphpetsc.particles.layouts import generate
from sphpetsc.problems.problem import Problem
from sphpetsc.problems.solutions3d import SOLUTIONS3D, get_problem3d


@pytest.mark.parametrize("name", sorted(SOLUTIONS3D))
def test_solutions_laplacian_and_gradient_match_differences(name):
    pr = SOLUTIONS3D[name]
    x = 0.1 + 0.8 * np.random.default_rng(3).random((50, 3))
    h = 1e-3
    lap = np.zeros(len(x))
    grad = np.zeros((len(x), 3))
    u0 = pr.exact_values(x)
    for a in range(3):
        e = np.zeros(3)
        e[a] = h
        up, um = pr.exact_values(x + e), pr.exact_values(x - e)
        lap += (up - 2 * u0 + um) / h**2
        grad[:, a] = (up - um) / (2 * h)
    scale = max(1.0, np.abs(pr.rhs(x)).max())
    assert np.abs(lap - pr.rhs(x)).max() < 2e-4 * scale  # O(h²) of the difference
    assert np.abs(grad - pr.exact_gradient(x)).max() < 1e-4 * scale
    assert np.array_equal(pr.boundary_values(x), u0)


def test_solutions3d_are_problems_and_u3_vanishes_on_the_cube():
    pr = get_problem3d("u3")
    assert isinstance(pr, Problem) and pr.is_laplace
    faces = Box().boundary_points(0.1)
    assert np.abs(pr.exact_values(faces)).max() < 1e-14
    with pytest.raises(ValueError, match="3D solution must be one of"):
        get_problem3d("u5")
    with pytest.raises(ValueError, match=r"not finite at \(0, 0, 0\)"):
        Problem(f=lambda x, y, z: 1 / x, g=lambda x, y, z: x).rhs(np.zeros((1, 3)))


def _cubic(p):
    x, y, z = p.T
    return x**3 + y**2 * z - 2 * x * z + 1


def _lap_cubic(p):
    x, _, z = p.T
    return 6 * x + 2 * z


def _quadratic(p):
    x, y, z = p.T
    return x**2 + 2 * y**2 - z**2 + x * y


def test_fd7_exact_on_cubics_in_a_box_and_quadratics_in_a_ball():
    b = fd7(Box(0, 0, 0, 1, 2, 1), (6, 9, 7), _lap_cubic, _cubic)
    u = sla.spsolve(b.matrix.tocsc(), b.rhs)
    assert np.abs(u - _cubic(b.points)).max() < 1e-12
    assert b.quality == 1.0 and b.nnz_per_row < 7
    # Shortley–Weller at a sphere: exact on quadratics, arms cut to fractions
    s = fd7(Ball(0.1, 0, 0, 0.9), 10, lambda p: np.full(len(p), 4.0), _quadratic)
    u = sla.spsolve(s.matrix.tocsc(), s.rhs)
    assert np.abs(u - _quadratic(s.points)).max() < 1e-11
    assert 0 < s.quality < 0.5


@pytest.mark.parametrize("domain", [Box(), Ball(0.5, 0.5, 0.5, 0.5)])
def test_fd7_second_order(domain):
    pr = SOLUTIONS3D["p3"]
    d = []
    for n in (8, 16):
        b = solve_baseline(fd7(domain, n, pr.rhs, pr.exact_values))
        ex = pr.exact_values(b.points)
        d.append(np.abs(b.u - ex).max() / np.abs(ex).max())
    order = np.log2(d[0] / d[1])
    assert 1.8 < order < 2.4, d  # measured 2.13 (cube), 2.19 (ball)


@pytest.mark.parametrize("domain", [Box(), Ball(), Shell(0.5, 0.5, 0.5, 0.2, 0.5)])
def test_p1_exact_on_linear_and_drops_tetrahedra_outside(domain):
    pr = SOLUTIONS3D["u1"]
    p = generate(domain, 1500, "halton")
    b = p1(p.points, p.boundary, domain, pr.rhs, pr.exact_values)
    u = sla.spsolve(b.matrix.tocsc(), b.rhs)
    assert np.abs(u - pr.exact_values(b.points)).max() < 1e-12
    # flat tetrahedra on the box faces, none in the ball, the shell's hole
    assert (b.dropped > 0) == (not isinstance(domain, Ball))
    assert b.matrix.shape[0] == p.n_interior - b.info["exposed"]
    assert 10 < b.nnz_per_row < 20
    if isinstance(domain, Box):
        assert b.info["exposed"] == 0
    else:  # interior particles outside the boundary polyhedron; as rows they spoil u
        assert b.info["exposed"] > 0
        k = p1(p.points, p.boundary, domain, pr.rhs, pr.exact_values, exposed="keep")
        uk = sla.spsolve(k.matrix.tocsc(), k.rhs)
        assert np.abs(uk - pr.exact_values(k.points)).max() > 1e-3


def test_p1_about_second_order_on_halton():
    pr = SOLUTIONS3D["p3"]
    d = []
    for n in (1000, 8000):
        p = generate(Box(), n, "halton")
        b = solve_baseline(p1(p.points, p.boundary, Box(), pr.rhs, pr.exact_values))
        ex = pr.exact_values(b.points)
        d.append(np.abs(b.u - ex).max() / np.abs(ex).max())
    order = np.log2(d[0] / d[1])  # the spacing halves from 1,000 to 8,000
    assert 1.6 < order < 2.6, d  # measured 3.07e-3 -> 7.26e-4: 2.08
