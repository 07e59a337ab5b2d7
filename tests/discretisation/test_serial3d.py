"""The serial 3D solve (sphpetsc.discretisation.serial3d): the per-particle row is the
fit's Laplacian plus (W/h²) times its residual, polynomials of the fit's degree are
solved exactly, and the default converges at high order."""

from dataclasses import replace

import numpy as np
import pytest
from scipy.spatial import cKDTree

from sphpetsc.discretisation import kernels3d
from sphpetsc.discretisation.ball_rules import ball_rule
from sphpetsc.discretisation.serial3d import PRESETS, Scheme3D, assemble, relative_error, solve
from sphpetsc.fit import monomials
from sphpetsc.geometry.solids import Ball, Box, Shell
from sphpetsc.particles.layouts3d import generate


def _poly(p):
    x, y, z = p.T
    return x**5 - 2 * x * y**2 * z**2 + z**3 * y - 3 * x * y + y**4 * z + 1.0


def _lap_poly(p):
    x, y, z = p.T
    return (20 * x**3 - 4 * x * z**2 - 4 * x * y**2 + 6 * z * y + 12 * y**2 * z)


@pytest.mark.parametrize("centre", [True, False])
def test_row_is_fit_laplacian_plus_weighted_residual(centre):
    dom = Box()
    parts = generate(dom, 700, "halton", seed=2)
    pts, bnd = parts.points, parts.boundary
    rng = np.random.default_rng(0)
    data = rng.normal(size=len(pts))  # no polynomial anywhere
    lookup = {tuple(p): v for p, v in zip(pts[bnd], data[bnd])}

    def g(p):
        return np.array([lookup[tuple(q)] for q in p])

    # boundary "none": h_i = h everywhere and no node takes g (nodes outside D are the
    # fit's); the identity does not depend on where the nodes are
    sch = replace(PRESETS["lsq4p"], centre=centre, boundary="none")
    sysm = assemble(pts, bnd, dom, lambda p: np.zeros(len(p)), g, sch, parts.spacing)
    inner = sysm.interior
    rule = ball_rule(sch.rule)
    wj = kernels3d.node_weights(sch.kernel, rule.weights, rule.radii)
    wsum = wj.sum() if centre else wj[rule.radii > 0].sum()
    assert abs(wj.sum() - 36.0) < 1e-12
    scale = sysm.h**2 / (np.abs(wj).sum() if centre else np.abs(wj[rule.radii > 0]).sum())
    lap_h = -(sysm.matrix @ data[inner] - sysm.rhs) / scale
    tree = cKDTree(pts)
    e = monomials.exponents(5, 3)
    for i in range(0, len(inner), 37):
        x = pts[inner[i]]
        _, nb = tree.query(x, k=sch.neighbours)
        s = np.linalg.norm(pts[nb] - x, axis=1).max()
        vand = np.prod(((pts[nb] - x) / s)[:, None, :] ** e[None], axis=2)
        a = np.linalg.lstsq(vand, data[nb], rcond=None)[0]
        lap = sum(2 * a[monomials.index_of(2 * np.eye(3, dtype=int)[k], 5)] for k in range(3))
        expect = lap / s**2 + wsum / sysm.h[i] ** 2 * (a[0] - data[inner[i]])
        assert abs(lap_h[i] - expect) < 1e-9 * (abs(expect) + 1.0 / sysm.h[i] ** 2)


@pytest.mark.parametrize("scheme, poly", [("lsq4p", 5), ("lsqp", 3), ("lsq", 3)])
@pytest.mark.parametrize("domain", [Box(), Ball(), Shell()])
def test_polynomials_of_the_fit_degree_are_solved_exactly(scheme, poly, domain):
    parts = generate(domain, 700 if poly == 5 else 400, "halton", seed=1)
    if poly == 5:
        u, f = _poly, _lap_poly
    else:
        def u(p):
            return p[:, 0] ** 3 - 2 * p[:, 0] * p[:, 1] * p[:, 2] + p[:, 2] ** 2 + 1.0

        def f(p):
            return 6 * p[:, 0] + 2.0
    s = assemble(parts.points, parts.boundary, domain, f, u, scheme, parts.spacing)
    sol, _ = solve(s, "lu")
    assert relative_error(sol, u(parts.points[s.interior])) < 1e-10


def test_scheme_checks():
    with pytest.raises(ValueError, match="does not integrate"):
        Scheme3D(rule=5)
    with pytest.raises(ValueError, match="neighbours must be"):
        Scheme3D(neighbours=40)
    with pytest.raises(ValueError, match="only fit='particle'"):
        Scheme3D(fit="node", boundary="none", centre=False, degree=3, neighbours=36,
                 kernel="brookshaw", rule=5)


@pytest.mark.slow
def test_default_converges_at_high_order_and_amg_agrees():
    def u(p):
        x, y, z = p.T
        return np.exp(x) * np.sin(y) * np.cos(z) + x * y * z

    def f(p):
        x, y, z = p.T
        return -np.exp(x) * np.sin(y) * np.cos(z)

    deltas = []
    for n in (1500, 5000):
        parts = generate(Box(), n, "halton")
        s = assemble(parts.points, parts.boundary, Box(), f, u, "lsq4p", parts.spacing)
        sol, _ = solve(s, "lu")
        deltas.append(relative_error(sol, u(parts.points[s.interior])))
    order = -3 * np.log(deltas[1] / deltas[0]) / np.log(5000 / 1500)
    assert order > 3.8, (deltas, order)
    pytest.importorskip("pyamg")
    ua, info = solve(s, "amg", rtol=1e-10)
    assert info["iterations"] < 60
    assert relative_error(ua, sol) < 1e-6
