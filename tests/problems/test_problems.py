"""Problems (sphpetsc.problems.problem): the paper's solutions and their Laplacians."""

from __future__ import annotations

import numpy as np
import pytest

from sphpetsc import (
    PAPER_SOLUTIONS,
    Problem,
    get_problem,
)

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



def test_problem_evaluates_every_coordinate_column():
    """A 3D problem needs no subclass: callables get (x, y, z), expressions take z, and
    the derived f, g_N and ∇u are those of three variables."""
    p3 = Problem(f=lambda x, y, z: x + y + z, g=lambda x, y, z: x * y * z)
    pts = np.array([[0.1, 0.2, 0.3], [1.0, 2.0, 3.0]])
    assert np.allclose(p3.rhs(pts), [0.6, 6.0])
    assert np.allclose(p3.boundary_values(pts), [0.006, 6.0])
    pe = Problem(exact="x**2 + y**2 + z**2", bc={"all": "neumann"})
    assert np.allclose(pe.rhs(pts), 6.0)
    assert np.allclose(pe.exact_gradient(pts), 2 * pts)
    nrm = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 1.0]])
    gn = pe.bc["all"].gn(pts, nrm)
    assert np.allclose(gn, 2 * pts[:, 2])
    # 2D as before: f(x, y), ∇u with two columns
    p2 = Problem(exact="x**2 * y")
    assert np.allclose(p2.rhs(np.array([[0.5, 3.0]])), 6.0)
    assert p2.exact_gradient(np.array([[0.5, 3.0]])).shape == (1, 2)
