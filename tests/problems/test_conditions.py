"""Problem data of issue 19: conditions, coefficients k and c, symbolic derivation of f,
g, g_N and g_R, and one clear line for every bad input."""

from __future__ import annotations

import numpy as np
import pytest

from sphpetsc.geometry.shapes import Annulus, Disk, UnitSquare
from sphpetsc.problems.expressions import problem_from_strings
from sphpetsc.problems.problem import (
    Dirichlet,
    Neumann,
    Problem,
    Robin,
    get_problem,
    parse_bc,
    parse_condition,
)

PTS = np.array([[0.3, 0.4], [0.9, 0.2], [0.55, 0.75]])
NRM = np.array([[1.0, 0.0], [0.0, -1.0], [0.6, 0.8]])
SQUARE_TAGS = ("left", "right", "bottom", "top")


def test_derivations_match_hand_computed_values():
    """u = x² y + y³, k = 1 + x², c = 3: ∇u = (2xy, x² + 3y²), Δu = 2y + 6y,
    ∇·(k∇u) = k Δu + ∇k·∇u = (1 + x²) 8y + 2x · 2xy, f = that − 3u."""
    p = Problem(exact="x**2*y + y**3", k="1 + x**2", c="3",
                bc={"left": Neumann(), "top": Robin(2.5), "bottom": Dirichlet()})
    x, y = PTS.T
    u = x**2 * y + y**3
    ux, uy = 2 * x * y, x**2 + 3 * y**2
    k = 1 + x**2
    f = k * 8 * y + 4 * x**2 * y - 3 * u
    assert np.allclose(p.rhs(PTS), f, rtol=1e-14, atol=1e-14)
    assert np.allclose(p.boundary_values(PTS), u, rtol=1e-15)
    assert np.allclose(p.exact_values(PTS), u, rtol=1e-15)
    assert np.allclose(p.k_values(PTS), k) and np.allclose(p.c_values(PTS), 3)
    assert np.allclose(p.k_gradient_values(PTS), np.column_stack([2 * x, 0 * x]))
    assert np.allclose(p.exact_gradient(PTS), np.column_stack([ux, uy]))
    flux = k * (ux * NRM[:, 0] + uy * NRM[:, 1])
    conds = p.conditions(UnitSquare())
    assert [type(c).__name__ for c in conds] == ["Neumann", "Dirichlet", "Dirichlet", "Robin"]
    assert np.allclose(p.condition_values(conds[0], PTS, NRM), flux, rtol=1e-14)
    assert np.allclose(p.condition_values(conds[3], PTS, NRM), flux + 2.5 * u, rtol=1e-14)
    assert np.allclose(p.condition_values(conds[2], PTS), u)
    # a user's data wins over derived data, as numbers, expressions (with nx, ny) or callables
    q = Problem(exact="x*y", bc={"left": Neumann(0.5), "right": Neumann("nx*x + ny"),
                                  "top": Robin(1, lambda pts, nrm: pts[:, 0] + nrm[:, 1]),
                                  "bottom": Dirichlet("2*x")})
    c = q.conditions(SQUARE_TAGS)
    assert np.all(q.condition_values(c[0], PTS, NRM) == 0.5)
    assert np.allclose(q.condition_values(c[1], PTS, NRM), NRM[:, 0] * x + NRM[:, 1])
    assert np.allclose(q.condition_values(c[3], PTS, NRM), x + NRM[:, 1])
    assert np.allclose(q.condition_values(c[2], PTS), 2 * x)


def test_laplace_case_is_unchanged():
    """k and c omitted: f is Δu from the same expression as before, and the old
    positional Problem(f, g, exact) keeps working."""
    p = problem_from_strings(exact="exp(x)*sin(y) + x*y")
    assert np.array_equal(p.rhs(PTS), Problem(exact="exp(x)*sin(y) + x*y").rhs(PTS))
    assert np.allclose(p.rhs(PTS), 0.0, atol=1e-14)
    assert p.is_laplace and p.conditions(Disk()) == (Dirichlet(),)
    u2 = get_problem("u2")
    old = Problem(u2.f, u2.g, u2.exact, "u2 again")
    assert old.name == "u2 again" and np.array_equal(old.rhs(PTS), u2.rhs(PTS))
    assert np.all(old.k_values(PTS) == 1) and np.all(old.c_values(PTS) == 0)
    assert np.all(old.k_gradient_values(PTS) == 0)


def test_all_and_overrides():
    p = Problem(exact="x + y", bc={"all": "neumann", "inner": "robin:2"})
    conds = p.conditions(Annulus())
    assert isinstance(conds[0], Robin) and conds[0].alpha == 2.0  # inner
    assert isinstance(conds[1], Neumann)  # outer, from all
    with pytest.raises(ValueError, match="unknown boundary tag 'inner'"):
        p.conditions(("boundary",))  # a tag named must exist, even beside all
    q = Problem(exact="x + y", bc={"all": "neumann"})
    assert q.conditions(("boundary",))[0] == q.bc["all"]


def test_coefficient_forms():
    x, y = PTS.T
    # a callable k: no symbolic gradient (the fit must give it), f must be given
    p = Problem(f=lambda x, y: 0 * x, g=lambda x, y: x, k=lambda x, y: 2 + x)
    assert np.allclose(p.k_values(PTS), 2 + x) and p.k_gradient_values(PTS) is None
    # a number
    q = Problem(exact="x**2", k=2.0, c=1)
    assert np.allclose(q.rhs(PTS), 4 - x**2) and np.all(q.k_gradient_values(PTS) == 0)
    # one value per particle, by global id
    kk = np.linspace(1, 2, 10)
    r = Problem(f=lambda x, y: 0 * x, g=lambda x, y: x, k=kk)
    assert np.array_equal(r.k_values(PTS, ids=np.array([0, 9, 3])), kk[[0, 9, 3]])
    # from strings, with the command line's --bc and --gn
    s = problem_from_strings(f="1", g="0", k="1 + y", c="2", bc=["left:neumann",
                                                                  "top:robin:3"], gn="nx*y")
    c = s.conditions(SQUARE_TAGS)
    assert isinstance(c[0], Neumann) and isinstance(c[3], Robin) and c[3].alpha == 3
    assert np.allclose(s.condition_values(c[3], PTS, NRM), NRM[:, 0] * y)
    assert np.allclose(s.k_gradient_values(PTS), np.column_stack([0 * x, 1 + 0 * x]))


def test_parse_bc():
    assert parse_bc("top:robin:2") == ("top", Robin(2.0))
    assert parse_bc(" left : neumann ") == ("left", Neumann())
    assert parse_bc("inner:Dirichlet") == ("inner", Dirichlet())
    assert parse_condition("robin:0.5").alpha == 0.5
    assert parse_condition(Neumann(1.0)) == Neumann(1.0)


@pytest.mark.parametrize("spec,msg", [
    ("top", r"--bc 'top': expected TAG:KIND, KIND one of dirichlet, neumann, robin:ALPHA"),
    ("top:periodic", r"unknown boundary condition kind 'periodic'.*the kinds are dirichlet, "
                     r"neumann, robin:ALPHA"),
    ("top:robin", r"robin needs a number alpha > 0"),
    ("top:robin:-1", r"a Robin condition needs a number alpha > 0, got alpha=-1"),
    ("top:robin:0", r"alpha > 0, got alpha=0"),
    ("top:robin:nan", r"alpha > 0, got alpha=nan"),
    ("top:neumann:2", r"neumann takes no parameter"),
    (":neumann", r"the tag is empty"),
])
def test_bad_bc_specs(spec, msg):
    with pytest.raises(ValueError, match=msg) as exc:
        parse_bc(spec)
    assert "\n" not in str(exc.value)


def _bad(kind):
    """Each bad input: the call that raises."""
    square = UnitSquare()
    cases = {
        "unknown_tag": lambda: Problem(exact="x", bc={"side": "neumann"}).conditions(square),
        "unknown_kind": lambda: Problem(exact="x", bc={"left": "slip"}),
        "kind_object": lambda: Problem(exact="x", bc={"left": 3}),
        "alpha_zero": lambda: Robin(0),
        "alpha_bool": lambda: Robin(True),
        "alpha_str": lambda: Robin("2"),
        "k_negative": lambda: Problem(exact="x", k="x - 0.5").k_values(PTS),
        "k_zero_number": lambda: Problem(exact="x", k=0),
        "k_array_shape": lambda: Problem(f=lambda x, y: x, g=lambda x, y: x,
                                         k=np.ones((2, 2))),
        "k_array_ids": lambda: Problem(f=lambda x, y: x, g=lambda x, y: x,
                                       k=np.ones(3)).k_values(PTS),
        "k_array_negative": lambda: Problem(f=lambda x, y: x, g=lambda x, y: x,
                                            k=-np.ones(3)).k_values(PTS[:1], ids=[1]),
        "k_type": lambda: Problem(exact="x", k=[1, 2]),
        "c_negative": lambda: Problem(exact="x", c=-1),
        "c_negative_somewhere": lambda: Problem(exact="x", c="x - 0.5").c_values(PTS),
        "no_f": lambda: Problem(g=lambda x, y: x),
        "f_underivable": lambda: Problem(exact="x", k=lambda x, y: 1 + x),
        "no_flux_data": lambda: Problem(f=lambda x, y: x, g=lambda x, y: x,
                                        bc={"left": "neumann"}),
        "bad_expression": lambda: Problem(exact="x +* y"),
        "normal_not_allowed": lambda: Problem(exact="nx*x"),
        "bad_tag_name": lambda: Problem(exact="x", bc={"a:b": "neumann"}),
        "bc_not_mapping": lambda: Problem(exact="x", bc=["left:neumann"]),
        "flux_not_finite": lambda: Problem(exact="x", bc={"left": Neumann("1/(x - 0.3)")})
        .condition_values(Neumann(lambda p, n: 1 / (p[:, 0] - 0.3)), PTS, NRM),
    }
    return cases[kind]


@pytest.mark.parametrize("kind,msg", [
    ("unknown_tag", r"unknown boundary tag 'side'; this domain's tags are all, left, right, "
                    r"bottom, top"),
    ("unknown_kind", r"unknown boundary condition kind 'slip'"),
    ("kind_object", r"a boundary condition must be Dirichlet\(g\), Neumann\(gn\), Robin"),
    ("alpha_zero", r"alpha > 0, got alpha=0"),
    ("alpha_bool", r"alpha > 0, got alpha=True"),
    ("alpha_str", r"alpha > 0, got alpha='2'"),
    ("k_negative", r"the coefficient k must be > 0 in D; k = -0.2 at \(0.3, 0.4\)"),
    ("k_zero_number", r"the coefficient k must be > 0, got k=0"),
    ("k_array_shape", r"k as an array must hold one number per particle"),
    ("k_array_ids", r"k is given per particle: its values need the particles' global ids"),
    ("k_array_negative", r"the coefficient k must be > 0 in D; k = -1 at \(0.3, 0.4\)"),
    ("k_type", r"the coefficient k must be a function of the coordinates, an expression"),
    ("c_negative", r"the coefficient c must be ≥ 0, got c=-1"),
    ("c_negative_somewhere", r"the coefficient c must be ≥ 0 in D; c = -0.2 at \(0.3, 0.4\)"),
    ("no_f", r"a problem needs f, or an exact solution given as an expression"),
    ("f_underivable", r"f cannot be derived: the coefficient k is not an expression"),
    ("no_flux_data", r"the neumann condition on 'left' needs its data g_N \(or an exact "
                     r"solution and k given as expressions"),
    ("bad_expression", r"exact expression 'x \+\* y': not a valid expression"),
    ("normal_not_allowed", r"the name 'nx' is not allowed"),
    ("bad_tag_name", r"a boundary tag name must be a non-empty string without ':'"),
    ("bc_not_mapping", r"bc must be a mapping tag → condition"),
    ("flux_not_finite", r"the neumann data g_N is not finite at \(0.3, 0.4\)"),
])
def test_bad_problem_input_is_one_line(kind, msg):
    with pytest.raises(ValueError, match=msg) as exc:
        with np.errstate(all="ignore"):
            _bad(kind)()
    assert "\n" not in str(exc.value)


def test_particle_conditions_and_the_corner_rule():
    """Neumann on left and top of the square: the corner (1, 1) between top (Neumann) and
    right (Dirichlet) is Dirichlet; (0, 1) between two Neumann sides keeps left's with the
    bisector normal, whose data is k∇u·n there exactly."""
    from sphpetsc.particles.arrays import from_arrays
    from sphpetsc.particles.layouts import generate
    from sphpetsc.problems.problem import DIRICHLET, INTERIOR, NEUMANN, ROBIN

    sq = UnitSquare()
    p = generate(sq, 400, "grid")
    prob = Problem(exact="exp(x)*sin(y) + x*y", k="2 + x",
                   bc={"left": "neumann", "top": "neumann", "bottom": "robin:3"})
    pc = prob.particle_conditions(p)
    assert np.all(pc.kind[~p.boundary] == INTERIOR) and np.all(np.isnan(pc.data[~p.boundary]))
    names = p.tag_names
    x, y = p.points.T

    def at(px, py):
        return int(np.flatnonzero((x == px) & (y == py))[0])

    assert pc.kind[at(1, 1)] == DIRICHLET and names[pc.tag[at(1, 1)]] == "right"
    assert pc.kind[at(0, 1)] == NEUMANN and names[pc.tag[at(0, 1)]] == "left"
    assert pc.kind[at(0, 0)] == ROBIN and pc.alpha[at(0, 0)] == 3  # bottom leaves (0, 0)
    assert pc.kind[at(1, 0)] == DIRICHLET  # right
    s = np.sqrt(0.5)
    k, ux, uy = 2.0, np.sin(1.0) + 1.0, np.cos(1.0)  # k and ∇u at (0, 1)
    assert pc.data[at(0, 1)] == pytest.approx(k * (-s * ux + s * uy), rel=1e-13)
    side = p.boundary & (x == 0) & (y > 0) & (y < 1)
    assert np.all(pc.kind[side] == NEUMANN)
    assert np.allclose(pc.data[side], -(2 + x[side]) * (np.sin(y[side]) + y[side]))
    dir_ = pc.kind == DIRICHLET
    assert np.allclose(pc.data[dir_], np.exp(x[dir_]) * np.sin(y[dir_]) + x[dir_] * y[dir_])
    assert np.array_equal(pc.unknown, pc.kind != DIRICHLET)
    # a free surface: flagged interior particles are Dirichlet with their value, or g
    inner = p.interior
    mask = inner[:, 1] > 0.9
    vals = np.where(inner[:, 0] > 0.5, 0.0, np.nan)
    q = from_arrays(sq, inner, p.points[p.boundary], dirichlet=mask, values=vals)
    qc = prob.particle_conditions(q)
    flag = q.dirichlet
    assert np.all(qc.kind[flag] == DIRICHLET) and np.all(qc.tag[flag] == -1)
    given = flag & ~np.isnan(q.dirichlet_values)
    assert given.any() and np.all(qc.data[given] == 0)
    qx, qy = q.points[flag & ~given].T
    assert np.allclose(qc.data[flag & ~given], np.exp(qx) * np.sin(qy) + qx * qy)
