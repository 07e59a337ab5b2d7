"""The fourth- and sixth-order presets (moment-corrected kernels, docs/method/kernels.md).

- exactness: a polynomial of the fit's degree, given its exact values, has its Laplacian
  reproduced by every interior row (the kernel's moments, the rule's degree and the fit
  all exact for it), to round-off;
- linear u through the whole serial solve, to round-off;
- the QR fit of degree ≥ 5 against a pseudo-inverse reference, and its accuracy against
  the normal equations;
- serial convergence orders on small counts (docs/results/highorder/highorder.md has the
  full study).
"""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp

from sphpetsc import UnitSquare, generate, get_problem, get_scheme
from sphpetsc.discretisation.circle_rules import circle_rule
from sphpetsc.discretisation.kernels import kernel_order
from sphpetsc.discretisation.schemes import PRESETS, Scheme
from sphpetsc.discretisation.serial import solve_serial
from sphpetsc.discretisation.stencil import assemble_rows
from sphpetsc.fit.interpolation import DEGREES, LeastSquaresInterpolator
from sphpetsc.fit.monomials import exponents
from sphpetsc.problems.problem import Problem

DOM = UnitSquare()
X, Y = sp.symbols("x y")
HIGH = ("lsq4", "lsq6")


def _polynomial_problem(degree: int, seed: int = 0) -> Problem:
    """A random polynomial of total degree ``degree`` with f = Δp, g = p (via sympy)."""
    rng = np.random.default_rng(seed)
    expr = sum(rng.normal() * X**a * Y ** (d - a) for d in range(degree + 1)
               for a in range(d + 1))
    u = sp.lambdify((X, Y), expr, "numpy")
    f = sp.lambdify((X, Y), sp.diff(expr, X, 2) + sp.diff(expr, Y, 2), "numpy")
    return Problem.from_solution(lambda x, y: u(x, y) + 0.0 * x, lambda x, y: f(x, y) + 0.0 * x,
                                 name=f"p{degree}")


def test_presets_are_consistent():
    for name in HIGH:
        s = PRESETS[name]
        order = kernel_order(s.kernel)
        assert s.degree == order + 1  # the fit's error O(dx^(d+1)) / h² = O(h^order)
        # the rule integrates the row's integrand, w (degree order) times a degree-d fit
        assert circle_rule(s.quadrature).degree >= order + s.degree
        assert s.as_dict()["kernel"] == s.kernel
    assert PRESETS["lsq"].kernel == "brookshaw"


def test_scheme_validates_kernel_and_degree():
    with pytest.raises(ValueError, match=r"kernel must be one of \['brookshaw', 'corrected4'"):
        Scheme(kernel="wendland")
    with pytest.raises(ValueError, match=r"degree must be one of \[1, 2, 3, 4, 5, 6, 7\]"):
        Scheme(degree=8, neighbours=60)
    with pytest.raises(ValueError, match=r"neighbours must be an integer ≥ 21"):
        get_scheme("lsq4", neighbours=20)
    assert DEGREES == (1, 2, 3, 4, 5, 6, 7)


@pytest.mark.parametrize("name", ["lsq", *HIGH])
@pytest.mark.parametrize("layout", ["halton", "jitter", "grid"])
def test_rows_exact_on_polynomials_of_the_fit_degree(name, layout):
    scheme = get_scheme(name)
    n = 300 if name == "lsq6" else 600
    p = generate(DOM, n, layout, seed=0)
    prob = _polynomial_problem(scheme.degree, seed=1)
    rows = np.flatnonzero(~p.boundary)
    lr = assemble_rows(p.points, p.boundary, p.ids, rows, DOM, prob, scheme, p.spacing,
                       row_scaling="none")
    exact = prob.exact_values(p.points)
    f = prob.rhs(p.points[rows])
    # A = −Δ_h and b = −f + (boundary part), so A p − b = f − Δ_h p: the row's error
    err = np.abs(lr.to_scipy(len(p)) @ exact - lr.rhs)
    # relative to |Δp|, loosened where the shrink rule makes h_i small: the row divides the
    # round-off of the values (ε‖p‖) by h_i² (measured: ≤ 2e-9 absolute at h_i = 4e-4)
    h = scheme.kappa * p.spacing
    tol = 1e-10 * np.maximum(np.abs(f).max(), np.abs(exact).max() * (h / lr.h) ** 2)
    assert np.all(err <= tol), (err / tol).max()
    if layout != "halton":
        return
    # and one degree more is not reproduced (the test can fail)
    prob2 = _polynomial_problem(scheme.degree + 1, seed=1)
    lr2 = assemble_rows(p.points, p.boundary, p.ids, rows, DOM, prob2, scheme, p.spacing,
                        row_scaling="none")
    err2 = np.abs(lr2.to_scipy(len(p)) @ prob2.exact_values(p.points) - lr2.rhs)
    assert err2.max() > 1e-6 * np.abs(prob2.rhs(p.points[rows])).max()


@pytest.mark.parametrize("name", HIGH)
def test_linear_solution_to_round_off(name):
    p = generate(DOM, 400, "halton", seed=2)
    sol = solve_serial(p, get_problem("u1"), get_scheme(name))
    assert sol.delta < 1e-11, sol.delta


@pytest.mark.parametrize("degree,k", [(5, 30), (6, 40), (7, 50)])
def test_qr_fit_matches_pseudoinverse_and_beats_normal_equations(degree, k):
    rng = np.random.default_rng(degree)
    pts = rng.random((2000, 2))
    ids = np.arange(len(pts))
    q = 0.2 + 0.6 * rng.random((400, 2))
    qr = LeastSquaresInterpolator(pts, ids, degree, k)  # QR by default from degree 5
    assert qr.fit == "qr"
    a = qr(q)
    b = LeastSquaresInterpolator(pts, ids, degree, k, fit="cholesky")(q)
    assert np.array_equal(a.indices, b.indices)
    z = (pts[a.indices] - q[:, None, :]) / a.reach[:, None, None]
    ex = exponents(degree, 2)
    vand = z[..., 0, None] ** ex[:, 0] * z[..., 1, None] ** ex[:, 1]
    ref = np.linalg.pinv(vand)[:, 0, :]  # the constant's row of V⁺ (SVD)
    assert np.abs(a.coefficients - ref).max() < 1e-12
    # polynomial reproduction: QR to ~κε, the normal equations to ~κ²ε
    poly = (1.0 + pts[:, 0] + 2.0 * pts[:, 1]) ** degree
    want = (1.0 + q[:, 0] + 2.0 * q[:, 1]) ** degree
    err_qr = np.abs((a.coefficients * poly[a.indices]).sum(axis=1) - want).max()
    err_ne = np.abs((b.coefficients * poly[b.indices]).sum(axis=1) - want).max()
    assert err_qr < 1e-10 * np.abs(want).max()
    if degree == 7:
        assert err_qr < err_ne / 10, (err_qr, err_ne)


def test_widening_fits_grid_boundary():
    # 30 grid neighbours of a point next to y = 0 lie on 5 rows: no quintic through them.
    # The degree-5 fit widens to more neighbours (and its reach grows with it); a cubic
    # of the same set is fine with 30
    p = generate(DOM, 900, "grid", seed=0)
    q = np.array([[0.5, 0.0016], [0.5, 0.5]])
    it = LeastSquaresInterpolator(p.points, p.ids, 5, 30)
    res = it(q)
    assert res.indices.shape[1] > 30
    assert res.reach[0] > res.reach[1]
    assert np.count_nonzero(res.coefficients[1]) <= 30
    f = (p.points[:, 0] + 0.5 * p.points[:, 1]) ** 5
    got = (res.coefficients * f[res.indices]).sum(axis=1)
    assert np.allclose(got, (q[:, 0] + 0.5 * q[:, 1]) ** 5, rtol=1e-10, atol=1e-12)
    no_widen = LeastSquaresInterpolator(p.points, p.ids, 5, 30, widen=False)
    with pytest.raises(ValueError, match="do not determine a degree-5 polynomial"):
        no_widen(q)


def _order(scheme: str, layout: str, counts: tuple[int, int], problem: str) -> float:
    d = [solve_serial(generate(DOM, n, layout, seed=0), get_problem(problem),
                      get_scheme(scheme)).delta for n in counts]
    return float(np.log(d[0] / d[1]) / np.log(np.sqrt(counts[1] / counts[0])))


@pytest.mark.slow
def test_lsq4_fourth_order():
    order = _order("lsq4", "halton", (900, 2500), "u4")
    assert 3.5 <= order <= 5.5, order


@pytest.mark.slow
def test_lsq6_sixth_order():
    order = _order("lsq6", "halton", (400, 900), "u4")
    assert 5.0 <= order <= 8.0, order


def test_brookshaw_node_weights_are_the_papers():
    # the stencil's weights of the default kernel: 24 B_j (1 − ρ_j²) (METHOD.md eq. 14)
    from sphpetsc.discretisation.kernels import node_weights

    for n in (7, 21):
        rule = circle_rule(n)
        want = 24.0 * rule.weights * (1.0 - rule.radii**2)
        got = node_weights("brookshaw", rule.weights, rule.radii)
        assert np.allclose(got, want, rtol=1e-15, atol=0.0)


def test_solver_options_validated():
    s = get_scheme("lsq4", solver_options={"pc_hypre_boomeramg_strong_threshold": 0.5})
    assert s.solver_options == (("pc_hypre_boomeramg_strong_threshold", "0.5"),)
    assert s.as_dict()["solver_options"] == {"pc_hypre_boomeramg_strong_threshold": "0.5"}
    assert "solver_options" not in get_scheme("lsq", solver_options=()).as_dict()
    with pytest.raises(ValueError, match="without the leading dash"):
        Scheme(solver_options=(("-ksp_type", "cg"),))
    with pytest.raises(ValueError, match="solver_options must be pairs"):
        Scheme(solver_options=(1, 2))
