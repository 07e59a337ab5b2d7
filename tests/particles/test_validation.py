"""Bad input fails early with a ValueError that names the parameter and what is allowed."""

from __future__ import annotations

import numpy as np
import pytest

from sphpetsc import (
    Rectangle,
    Scheme,
    UnitSquare,
    circle_rule,
    from_arrays,
    generate,
    get_problem,
    get_scheme,
    solve_serial,
)
from sphpetsc.fit.interpolation import LeastSquaresInterpolator, make_interpolator

DOM = UnitSquare()


# ---------------------------------------------------------------------------- counts, seeds


@pytest.mark.parametrize("n", [0, -1, -100, 10.5, 100.0, "100", None, True, np.float64(3)])
@pytest.mark.parametrize("layout", ["grid", "halton"])
def test_bad_particle_counts(n, layout):
    with pytest.raises(ValueError, match=r"particles .*must be a positive integer"):
        generate(DOM, n, layout)


def test_numpy_integer_count_accepted():
    assert generate(DOM, np.int64(50), "halton").n_interior == 50


@pytest.mark.parametrize("seed", [-1, -7, 1.5, "0", True])
def test_bad_seed(seed):
    with pytest.raises(ValueError, match=r"seed must be a non-negative integer"):
        generate(DOM, 50, "jitter", seed=seed)


# ---------------------------------------------------------------------------- names


def test_unknown_layout():
    with pytest.raises(ValueError, match=r"layout must be one of \['grid', 'jitter', 'halton'\]"):
        generate(DOM, 50, "hexagonal")


def test_unknown_scheme():
    msg = r"scheme must be one of \['paper', 'robust', 'lsq'[^]]*\]"
    with pytest.raises(ValueError, match=msg):
        get_scheme("fem")


@pytest.mark.parametrize("q", [5, 0, 9, 20])
def test_unknown_quadrature(q):
    with pytest.raises(ValueError, match=r"quadrature must be one of \[7, 21[^]]*\]"):
        get_scheme("lsq", quadrature=q)
    with pytest.raises(ValueError, match=r"quadrature must be one of .*7, 21"):
        Scheme(quadrature=q)
    with pytest.raises(ValueError, match=r"quadrature must be one of .*7, 21"):
        circle_rule(q)


def test_unknown_interpolation():
    msg = r"interpolation must be one of \['nearest3', 'delaunay', 'lsq', 'lsqp', 'lsqpa'\]"
    with pytest.raises(ValueError, match=msg):
        get_scheme("lsq", interpolation="rbf")
    pts = np.random.default_rng(0).random((30, 2))
    with pytest.raises(ValueError, match=msg):
        make_interpolator("rbf", pts, np.arange(30), 0.1)


@pytest.mark.parametrize("name", ["u0", "u5", "U1", "", "sin"])
def test_unknown_solution(name):
    with pytest.raises(ValueError, match=r"solution must be one of \['u1', 'u2', 'u3', 'u4'\]"):
        get_problem(name)


def test_unknown_boundary_rule():
    with pytest.raises(ValueError, match=r"boundary must be one of \['shrink', 'floor'\]"):
        get_scheme("robust", boundary="ghost")


# ---------------------------------------------------------------------------- kappa


@pytest.mark.parametrize("kappa", [0, 0.0, -1, -2.5, float("nan"), float("inf"), -float("inf"),
                                   "two", [2.0]])
def test_bad_kappa(kappa):
    with pytest.raises(ValueError, match=r"kappa must be a positive number"):
        get_scheme("lsq", kappa=kappa)
    with pytest.raises(ValueError, match=r"kappa must be a positive number"):
        Scheme(kappa=kappa)


def test_good_kappa_changes_h():
    p = generate(DOM, 100, "halton")
    s1 = solve_serial(p, get_problem("u3"), get_scheme("robust", kappa=1.5))
    s2 = solve_serial(p, get_problem("u3"), get_scheme("robust", kappa=3.0))
    assert s1.rows.h.max() == pytest.approx(1.5 * p.spacing)
    assert s2.rows.h.max() == pytest.approx(3.0 * p.spacing)


def test_kappa_string_rejected():
    with pytest.raises(ValueError, match=r"kappa"):
        get_scheme("lsq", kappa="2")


# ---------------------------------------------------------------------------- lsq


@pytest.mark.parametrize("degree,k,need", [(3, 9, 10), (3, 5, 10), (2, 5, 6), (4, 14, 15),
                                           (1, 2, 3)])
def test_lsq_too_few_neighbours(degree, k, need):
    with pytest.raises(ValueError, match=rf"neighbours must be an integer ≥ {need}"):
        get_scheme("lsq", degree=degree, neighbours=k)
    pts = np.random.default_rng(0).random((40, 2))
    with pytest.raises(ValueError, match=rf"neighbours must be an integer ≥ {need}"):
        LeastSquaresInterpolator(pts, np.arange(40), degree=degree, k=k)


def test_lsq_neighbours_nine_for_cubic():
    with pytest.raises(ValueError, match=r"neighbours .*≥ 10.*degree-3"):
        get_scheme("lsq", neighbours=9)
    # enough neighbours: accepted
    assert get_scheme("lsq", neighbours=10).neighbours == 10


@pytest.mark.parametrize("degree", [0, 8, -1])
def test_lsq_bad_degree(degree):
    with pytest.raises(ValueError, match=r"degree must be (1, 2, 3 or 4|one of \[1, 2, 3,[^]]*\])"):
        get_scheme("lsq", degree=degree)
    pts = np.random.default_rng(0).random((40, 2))
    with pytest.raises(ValueError, match=r"degree must be (1, 2, 3 or 4|one of \[1, 2, 3,[^]]*\])"):
        LeastSquaresInterpolator(pts, np.arange(40), degree=degree, k=30)


@pytest.mark.parametrize("degree", [2.0, "2", True])
def test_lsq_non_integer_degree_rejected(degree):
    # a float 2.0 is refused, not rounded: the fit's degree is a count of monomials
    with pytest.raises(ValueError, match=r"degree must be one of \[1, 2, 3,[^]]*\], got "):
        get_scheme("lsq", degree=degree, neighbours=12)


def test_lsq_integer_degree_two_solves_linear_exactly():
    sch = get_scheme("lsq", degree=2, neighbours=12)
    assert solve_serial(generate(DOM, 100, "halton"), get_problem("u1"), sch).delta < 1e-10


def test_lsq_too_few_particles():
    pts = np.random.default_rng(0).random((15, 2))
    with pytest.raises(ValueError, match=r"at least 20 particles"):
        LeastSquaresInterpolator(pts, np.arange(15), degree=3, k=20)


# ---------------------------------------------------------------------------- from_arrays


def test_interior_outside_domain():
    pts = np.array([[0.5, 0.5], [1.2, 0.3], [0.2, 0.2]])
    with pytest.raises(ValueError, match=r"interior particle\(s\) lie outside the domain.*"
                                         r"strictly inside"):
        from_arrays(DOM, pts)


@pytest.mark.parametrize("bad", [[1.0, 0.3], [0.0, 0.7], [0.4, 0.0], [0.4, 1.0], [1.0, 1.0]])
def test_interior_on_boundary(bad):
    pts = np.array([[0.5, 0.5], bad, [0.2, 0.2]])
    with pytest.raises(ValueError, match=r"interior particle\(s\) lie on the boundary.*"
                                         r"strictly inside"):
        from_arrays(DOM, pts)


def test_interior_just_inside_is_accepted():
    pts = np.array([[0.5, 0.5], [1.0 - 1e-6, 0.3], [0.2, 0.2]])
    p = from_arrays(DOM, pts)
    assert p.n_interior == 3


def test_duplicate_particles():
    pts = np.array([[0.5, 0.5], [0.2, 0.3], [0.5, 0.5]])
    with pytest.raises(ValueError, match=r"duplicate particles"):
        from_arrays(DOM, pts)
    # nearly duplicate (closer than 1e-9 of the spacing)
    pts = np.array([[0.5, 0.5], [0.2, 0.3], [0.5, 0.5 + 1e-13]])
    with pytest.raises(ValueError, match=r"duplicate particles"):
        from_arrays(DOM, pts)
    # a duplicated boundary particle
    b = np.vstack([DOM.boundary_points(0.25), [[0.0, 0.0]]])
    with pytest.raises(ValueError, match=r"duplicate particles"):
        from_arrays(DOM, pts[:2], boundary=b)


def test_boundary_particle_off_boundary():
    b = np.vstack([DOM.boundary_points(0.25), [[0.5, 0.1]]])
    with pytest.raises(ValueError, match=r"boundary particle\(s\) are not on ∂D"):
        from_arrays(DOM, np.array([[0.5, 0.5]]), boundary=b)


@pytest.mark.parametrize("pts", [np.zeros((0, 2)), np.zeros((3, 3)), np.zeros(4), [[1, "a"]]])
def test_bad_interior_shape(pts):
    with pytest.raises(ValueError, match=r"interior particles must be (a non-empty|an) "
                                         r"array of shape"):
        from_arrays(DOM, pts)


def test_empty_share_accepted_with_totals():
    """A rank's empty share of a distributed set (the README's rank-0-holds-all case)."""
    p = from_arrays(DOM, np.zeros((0, 2)), np.zeros((0, 2)), spacing=0.1, totals=(100, 40))
    assert len(p) == 0 and p.n_interior == 100
    with pytest.raises(ValueError, match=r"every rank's share is empty"):
        from_arrays(DOM, np.zeros((0, 2)), np.zeros((0, 2)), spacing=0.1, totals=(0, 0))


def test_non_finite_coordinates():
    with pytest.raises(ValueError, match=r"interior particles contain NaN or infinite"):
        from_arrays(DOM, np.array([[0.5, np.nan], [0.2, 0.2]]))
    with pytest.raises(ValueError, match=r"boundary particles contain NaN or infinite"):
        from_arrays(DOM, np.array([[0.5, 0.5]]), boundary=np.array([[0.0, np.inf]]))


@pytest.mark.parametrize("spacing", [0, -0.1, float("nan"), float("inf")])
def test_bad_spacing(spacing):
    with pytest.raises(ValueError, match=r"spacing must be a positive number"):
        from_arrays(DOM, np.array([[0.5, 0.5]]), spacing=spacing)
    with pytest.raises(ValueError, match=r"boundary spacing must be positive"):
        DOM.boundary_points(spacing)


# ---------------------------------------------------------------------------- domain


@pytest.mark.parametrize("args", [(1.0, 0.0, 0.0, 1.0), (0.0, 0.0, 0.0, 1.0), (0.0, 1.0, 1.0, 1.0),
                                  (0.0, 2.0, 1.0, 1.0), (0.0, 0.0, float("nan"), 1.0),
                                  (0.0, 0.0, float("inf"), 1.0)])
def test_bad_rectangle(args):
    with pytest.raises(ValueError, match=r"rectangle needs finite x0 < x1 and y0 < y1"):
        Rectangle(*args)


def test_generate_needs_a_domain():
    class NotADomain:
        area = np.pi

    with pytest.raises(ValueError, match=r"domain must be a Domain \(Rectangle, Disk, Annulus, "
                                         r"Polygon, …\), got NotADomain"):
        generate(NotADomain(), 50, "grid")
    with pytest.raises(ValueError, match=r"domain must be a Domain"):
        from_arrays(NotADomain(), np.array([[0.5, 0.5]]))


def test_grid_layout_in_a_disk():
    from sphpetsc.geometry.shapes import Disk

    p = generate(Disk(), 50, "grid")
    assert p.n_interior == 50 and np.count_nonzero(~p.boundary) == 50


@pytest.mark.parametrize("part", [(0, 0), (3, 2), (-1, 2)])
def test_bad_part(part):
    with pytest.raises(ValueError, match=r"part"):
        generate(DOM, 50, "halton", part=part)
