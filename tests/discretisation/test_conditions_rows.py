"""Neumann and Robin rows (sphpetsc.discretisation.conditions, sphpetsc.fit.constrained):
exactness on polynomials, the shape of the rows, the constant null space, and orders."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from sphpetsc.discretisation.circle_rules import circle_rule
from sphpetsc.discretisation.conditions import (
    FluxData,
    flux_rows,
    gradients,
    interior_rows,
    rows_touching,
)
from sphpetsc.discretisation.kernels import node_weights
from sphpetsc.fit.constrained import conditioned_fit
from sphpetsc.fit.least_squares import nearest_neighbours

ROOT = Path(__file__).resolve().parents[2]


def _square(n_side: int = 24, seed: int = 0):
    """Jittered interior points of the unit square and a boundary ring with normals."""
    rng = np.random.default_rng(seed)
    g = (np.arange(1, n_side) / n_side)
    x, y = np.meshgrid(g, g)
    inner = np.c_[x.ravel(), y.ravel()] + rng.uniform(-0.2, 0.2, (x.size, 2)) / n_side
    t = np.arange(n_side + 1) / n_side
    sides = [np.c_[np.zeros_like(t), t], np.c_[np.ones_like(t), t],
             np.c_[t[1:-1], np.zeros(n_side - 1)], np.c_[t[1:-1], np.ones(n_side - 1)]]
    normals = [np.tile(v, (len(s), 1)) for v, s in
               zip(([-1, 0], [1, 0], [0, -1], [0, 1]), sides)]
    pts = np.vstack([inner, *sides])
    nrm = np.vstack([np.zeros_like(inner), *normals]).astype(float)
    side = np.concatenate([np.full(len(inner), -1)] + [np.full(len(s), i)
                                                       for i, s in enumerate(sides)])
    return pts, nrm, side


def _poly(p, deg):
    x, y = p[:, 0], p[:, 1]
    u = 1 + x - 2 * y + x * y + 0.5 * x**2 + y**3
    grad = np.c_[1 + y + x, -2 + x + 3 * y**2]
    lap = 1 + 6 * y
    if deg >= 5:
        u = u + x**4 * y - 0.3 * y**5
        grad = grad + np.c_[4 * x**3 * y, x**4 - 1.5 * y**4]
        lap = lap + 12 * x**2 * y - 6 * y**3
    return u, grad, lap


def _flux_data(pts, nrm, side, flux_sides, alpha=0.0, deg=3, k=None):
    u, grad, _ = _poly(pts, deg)
    kind = np.where(side < 0, -1, 0)
    kind[np.isin(side, flux_sides)] = 2 if alpha else 1
    kv = np.ones(len(pts)) if k is None else k
    data = np.where(kind == 0, u, np.nan)
    flux = kind >= 1
    al = np.where(flux, alpha, 0.0)
    data[flux] = kv[flux] * (grad[flux] * nrm[flux]).sum(1) + al[flux] * u[flux]
    return FluxData.from_conditions(kind, data, al, nrm, kv), u, grad


@pytest.mark.parametrize("deg", [3, 5])
def test_conditioned_fit_reproduces_polynomials_with_flux_data(deg):
    pts, nrm, side = _square()
    fd, u, _ = _flux_data(pts, nrm, side, [0, 3], alpha=2.0, deg=deg)
    centres = pts[side == 0][3:8] + np.array([0.01, 0.0])
    idx, _ = nearest_neighbours(pts, centres, 40)
    assert fd.flux[idx].any(axis=1).all()
    cf = conditioned_fit(pts, centres, idx, deg, fd.flux, nrm, fd.alpha, fd.k)
    d = np.where(fd.flux, fd.data, u)[idx]
    for target, want in ((cf.fits.value(centres)[1], _poly(centres, deg)[0]),
                         (cf.fits.laplacian()[1], _poly(centres, deg)[2])):
        cu, cg = cf.split(target)
        got = (cu * u[idx] + cg * np.nan_to_num(fd.data[idx])).sum(1)
        np.testing.assert_allclose(got, want, atol=1e-9)
        # the flux data carry weight: they are not ignored
        assert np.abs(cg).max() > 1e-3
    g = cf.fits.gradient()[1] * np.where(cf.flux, cf.data_scale, 1.0)[:, None, :]
    np.testing.assert_allclose(np.einsum("qdk,qk->qd", g, d), _poly(centres, deg)[1],
                               atol=1e-8)


def test_conditioned_fit_3d():
    rng = np.random.default_rng(3)
    pts = np.vstack([rng.random((300, 3)), np.c_[np.zeros(40), rng.random((40, 2))]])
    nrm = np.zeros_like(pts)
    nrm[300:, 0] = -1.0
    flux = np.zeros(len(pts), dtype=bool)
    flux[300:] = True
    centres = np.c_[np.full(4, 0.05), rng.random((4, 2))]
    idx, _ = nearest_neighbours(pts, centres, 30)
    cf = conditioned_fit(pts, centres, idx, 2, flux, nrm)
    u = pts[:, 0] ** 2 + pts[:, 1] * pts[:, 2]
    gn = -2 * pts[:, 0]  # n·∇u on x = 0 with n = (−1, 0, 0)
    cu, cg = cf.split(cf.fits.laplacian()[1])
    np.testing.assert_allclose((cu * u[idx] + cg * gn[idx]).sum(1), 2.0, atol=1e-10)


def test_flux_rows_unit_diagonal_no_flux_columns_and_exact():
    pts, nrm, side = _square()
    fd, u, _ = _flux_data(pts, nrm, side, [0, 3], alpha=0.0, deg=3)
    blk = flux_rows(pts, np.arange(len(pts)), fd, 3, 20)
    assert len(blk.rows) == fd.flux.sum()
    np.testing.assert_allclose(blk.diagonal(), 1.0)
    cols = blk.cols[blk.cols >= 0]
    own = np.broadcast_to(blk.rows[:, None], blk.cols.shape)[blk.cols >= 0]
    assert not np.any(fd.flux[cols] & (cols != own))
    assert not np.any(fd.known[cols])
    lhs = np.where(blk.cols >= 0, blk.vals * u[np.maximum(blk.cols, 0)], 0).sum(1)
    np.testing.assert_allclose(lhs, blk.rhs, atol=1e-10)  # exact for a cubic


@pytest.mark.parametrize("per_particle, deg, rule, kernel, k", [
    (True, 5, 21, "corrected4", 45), (False, 3, 7, "brookshaw", 20)])
def test_interior_rows_exact_and_constants(per_particle, deg, rule, kernel, k):
    pts, nrm, side = _square(30)
    fd, u, _ = _flux_data(pts, nrm, side, [0, 1, 2, 3], deg=deg)  # all Neumann
    _, _, lap = _poly(pts, deg)
    cr = circle_rule(rule)
    off = cr.radii > 0
    w = node_weights(kernel, cr.weights[off], cr.radii[off])
    near = np.flatnonzero((side < 0) & (np.minimum(pts, 1 - pts).min(1) < 0.12))
    h = np.minimum(2 / 30, np.minimum(pts[near], 1 - pts[near]).min(1) / cr.radii.max())
    blk = interior_rows(pts, np.arange(len(pts)), near, h, fd, lap[near], cr.points[off],
                        w, deg, k, per_particle)
    ok = blk.cols >= 0
    assert not np.any(fd.flux[blk.cols[ok]])
    lhs = np.where(ok, blk.vals * u[np.maximum(blk.cols, 0)], 0).sum(1)
    np.testing.assert_allclose(lhs, blk.rhs, atol=1e-8 * np.abs(blk.rhs).max())
    # all-Neumann: every row reproduces constants, A·1 = 0
    assert np.abs(np.where(ok, blk.vals, 0).sum(1)).max() < 1e-12
    assert blk.diagonal().min() > 0


def test_variable_k_row_exact():
    pts, nrm, side = _square(30)
    kv = 1 + 0.5 * np.sin(2 * pts[:, 0]) * np.cos(pts[:, 1])
    kg = np.c_[np.cos(2 * pts[:, 0]) * np.cos(pts[:, 1]),
               -0.5 * np.sin(2 * pts[:, 0]) * np.sin(pts[:, 1])]
    fd, u, grad = _flux_data(pts, nrm, side, [0, 3], deg=5, k=kv)
    _, _, lap = _poly(pts, 5)
    f = kv * lap + (kg * grad).sum(1)
    cr = circle_rule(21)
    off = cr.radii > 0
    w = node_weights("corrected4", cr.weights[off], cr.radii[off])
    rows = np.flatnonzero((side < 0) & (pts[:, 0] < 0.15))
    blk = interior_rows(pts, np.arange(len(pts)), rows, np.full(len(rows), 0.05), fd,
                        f[rows], cr.points[off], w, 5, 45, True, k_gradient=kg[rows])
    lhs = np.where(blk.cols >= 0, blk.vals * u[np.maximum(blk.cols, 0)], 0).sum(1)
    np.testing.assert_allclose(lhs, blk.rhs, atol=1e-8)
    with pytest.raises(ValueError, match="one fit per particle"):
        interior_rows(pts, np.arange(len(pts)), rows, np.full(len(rows), 0.05), fd,
                      f[rows], cr.points[off], w, 3, 20, False, k_gradient=kg[rows])


def test_rows_touching_and_gradients():
    indptr, indices = np.array([0, 2, 3, 5]), np.array([0, 4, 1, 2, 3])
    mask = np.zeros(5, dtype=bool)
    mask[4] = True
    assert rows_touching(indptr, indices, mask).tolist() == [0]
    pts, nrm, side = _square()
    fd, u, grad = _flux_data(pts, nrm, side, [0, 3], deg=3)
    g = gradients(pts, np.arange(len(pts)), u, fd, 3, 20)
    np.testing.assert_allclose(g, grad, atol=1e-8)



# The orders, GMRES iterations and the all-Neumann null space are tested through the
# product's pipeline in tests/pipeline/test_bc_orders.py and test_boundary_conditions.py
# (the serial harness these tests once drove is gone from benchmarks/boundary_conditions.py).


def test_flux_form_rows():
    """The flux form (k_means): with k̄ = k everywhere it is the product form with ∇k = 0,
    to round-off; per node too, where a varying k is refused without it."""
    pts, nrm, side = _square(20)
    kv = np.full(len(pts), 2.5)
    fd, _u, _grad = _flux_data(pts, nrm, side, [0, 3], deg=5, k=kv)
    cr = circle_rule(21)
    off = cr.radii > 0
    w = node_weights("corrected4", cr.weights[off], cr.radii[off])
    rows = np.flatnonzero((side < 0) & (pts[:, 0] < 0.2))
    h = np.full(len(rows), 0.05)
    f = np.zeros(len(rows))
    kbar = np.full((len(rows), int(off.sum())), 2.5)
    for per_particle, deg, nb in ((True, 5, 45), (False, 3, 20)):
        a = interior_rows(pts, np.arange(len(pts)), rows, h, fd, f, cr.points[off], w, deg, nb,
                          per_particle)
        b = interior_rows(pts, np.arange(len(pts)), rows, h, fd, f, cr.points[off], w, deg, nb,
                          per_particle, k_gradient=np.ones((len(rows), 2)), k_means=kbar)
        np.testing.assert_allclose(b.vals, a.vals, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(b.rhs, a.rhs, rtol=1e-12, atol=1e-12)
