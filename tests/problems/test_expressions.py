"""Problems from strings (issue 10): symbolic Laplacian, numpy functions, and safety."""

from __future__ import annotations

import numpy as np
import pytest

import sphpetsc
from sphpetsc.geometry.polygon import LShape
from sphpetsc.particles.layouts import generate
from sphpetsc.problems.expressions import problem_from_strings
from sphpetsc.problems.symbolic import parse_expression

PTS = np.array([[0.3, 0.4], [0.9, 0.2], [0.55, 0.75]])


def test_laplacian_is_symbolic():
    p = problem_from_strings(exact="log(sqrt(x**2 + y**2)) + x*y**2")
    x, y = PTS.T
    assert np.allclose(p.rhs(PTS), 2 * x, rtol=1e-13, atol=1e-13)
    assert np.allclose(p.exact_values(PTS), np.log(np.hypot(x, y)) + x * y**2, rtol=1e-14)
    assert np.allclose(p.boundary_values(PTS), p.exact_values(PTS))
    q = problem_from_strings(exact="sin(3*x)*cos(2*y) + x**2")
    assert np.allclose(q.rhs(PTS), -13 * np.sin(3 * x) * np.cos(2 * y) + 2, rtol=1e-13)


def test_functions_and_constants():
    p = problem_from_strings(exact="atan2(y, x) + exp(-x)*cosh(y) + pi*e + "
                                   "sqrt(2)**2 - tanh(x)/2 + asin(x/2) + 1e-3")
    x, y = PTS.T
    ref = (np.arctan2(y, x) + np.exp(-x) * np.cosh(y) + np.pi * np.e + 2
           - np.tanh(x) / 2 + np.arcsin(x / 2) + 1e-3)
    assert np.allclose(p.exact_values(PTS), ref, rtol=1e-14)
    q = problem_from_strings(f="abs(x - 0.5)", g="-cos(y)")  # abs only where no Δ is taken
    assert np.allclose(q.rhs(PTS), np.abs(x - 0.5)) and np.allclose(q.boundary_values(PTS),
                                                                   -np.cos(y))


def test_constants_broadcast():
    p = problem_from_strings(exact="3")
    assert p.rhs(PTS).shape == (3,) and np.all(p.rhs(PTS) == 0)
    assert np.all(p.exact_values(PTS) == 3.0)
    q = problem_from_strings(f="-2", g="x")
    assert q.exact is None and np.all(q.rhs(PTS) == -2) and np.allclose(q.boundary_values(PTS),
                                                                         PTS[:, 0])


def test_f_and_g_given():
    p = problem_from_strings(exact="x**2 + y**2", f="4", g="x**2 + y**2")
    assert np.all(p.rhs(PTS) == 4)
    # only f given with exact: g from exact
    q = problem_from_strings(exact="x*y", f="0")
    assert np.allclose(q.boundary_values(PTS), PTS[:, 0] * PTS[:, 1])


def test_missing_pieces():
    with pytest.raises(ValueError, match=r"needs --exact EXPR, or both --f EXPR and --g EXPR"):
        problem_from_strings(f="1")
    with pytest.raises(ValueError, match=r"needs --exact"):
        problem_from_strings()


@pytest.mark.parametrize("expr,why", [
    ("__import__('os').system('touch PWNED')", r"\"__import__\('os'\)\.system\" is not an "
                                               r"allowed function"),
    ("().__class__.__bases__[0].__subclasses__()", r"is not an allowed function"),
    ("x.real", r"attribute access is not allowed"),
    ("(lambda: 1)()", r"is not an allowed function"),
    ("lambda: 1", r"a lambda is not allowed"),
    ("[t for t in (1, 2)]", r"a comprehension is not allowed"),
    ("sum(t for t in (1, 2))", r"'sum' is not an allowed function"),
    ("open('f')", r"'open' is not an allowed function"),
    ("eval('1')", r"'eval' is not an allowed function"),
    ("w + 1", r"the name 'w' is not allowed \(use x, y, z, pi, e"),
    ("X + 1", r"the name 'X' is not allowed"),
    ("'a'", r"the constant 'a' is not a number"),
    ("True", r"the constant True is not a number"),
    ("1j", r"the constant 1j is not a number"),
    ("x // 2", r"the operator // is not allowed"),
    ("x ^ 2", r"the operator \^ \(use \*\*\) is not allowed"),
    ("x < y", r"a comparison is not allowed"),
    ("x if y else 1", r"if/else is not allowed"),
    ("x[0]", r"indexing is not allowed"),
    ("(x := 2)", r"an assignment is not allowed"),
    ("sin(x, y)", r"sin takes 1 plain argument"),
    ("sin(x=1)", r"sin takes 1 plain argument"),
    ("x +", r"not a valid expression"),
    ("x = 1", r"not a valid expression"),
    ("", r"empty"),
    ("10**10**10", r"the constant power .* overflows"),
    ("1/0", r"infinite or undefined"),
    ("x" + "+x" * 1500, r"longer than 2000 characters"),
])
def test_rejected_expressions(tmp_path, monkeypatch, expr, why):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ValueError, match=why) as exc:
        problem_from_strings(exact=expr)
    msg = str(exc.value)
    assert "\n" not in msg and msg.startswith("exact expression")
    assert not (tmp_path / "PWNED").exists()


def test_nothing_is_executed(tmp_path, monkeypatch):
    """Not even in f or g, and not through sympy's parser."""
    monkeypatch.chdir(tmp_path)
    for kw in ("f", "g"):
        with pytest.raises(ValueError, match=rf"^{kw} expression .*not an allowed function"):
            problem_from_strings(**{"exact": "x", kw: "__import__('os').system('touch X')"})
    assert list(tmp_path.iterdir()) == []


def test_not_evaluable_laplacian():
    with pytest.raises(ValueError, match=r"Δ\(exact\) expression 'abs\(x\)': cannot be "
                                         r"evaluated with numpy"):
        problem_from_strings(exact="abs(x)")


def test_parse_expression_non_string():
    with pytest.raises(ValueError, match=r"exact expression must be a string, got int"):
        parse_expression(3, "exact")


def test_non_finite_values_reported():
    p = problem_from_strings(exact="log(x)")
    with pytest.raises(ValueError, match=r"problem function exact\(x, y\) is not finite at "
                                         r"\(-1, 0\)"):
        p.exact_values(np.array([[-1.0, 0.0]]))


def test_order_problem_from_exact_string_only():
    """A problem given only by its exact solution: order ≥ 1.8 on the L shape (smooth u),
    and x + y to round-off."""
    prob = problem_from_strings(exact="sin(2*x + y)*exp(x)")
    dom = LShape()
    counts = (2000, 5000, 12000)
    scheme = sphpetsc.get_scheme("lsq", degree=4, neighbours=30)
    deltas = [sphpetsc.solve(generate(dom, n, "halton", seed=0), prob, scheme).delta
              for n in counts]
    order = -2 * np.polyfit(np.log(counts), np.log(deltas), 1)[0]
    assert order >= 1.8, (order, deltas)
    lin = sphpetsc.solve_serial(generate(dom, 800, "halton"), problem_from_strings(
        exact="x + y"), sphpetsc.get_scheme("lsq"))
    assert lin.delta < 1e-10
