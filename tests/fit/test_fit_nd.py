"""Monomials and least-squares fits in d = 2 and 3 variables (sphpetsc.fit): the targets
reproduce every polynomial of the fit's degree to round-off, and not one degree more."""

import numpy as np
import pytest

from sphpetsc.fit import monomials
from sphpetsc.fit.least_squares import fit, nearest_neighbours


def test_counts_and_order():
    assert [monomials.n_monomials(p, 3) for p in (3, 5, 7)] == [20, 56, 120]
    assert [monomials.n_monomials(p, 2) for p in (3, 5, 7)] == [10, 21, 36]
    e = monomials.exponents(5, 3)
    assert len({tuple(r) for r in e}) == len(e)
    assert np.all(np.diff(e.sum(axis=1)) >= 0)  # by total degree
    # the 2D order of sphpetsc.fit.interpolation: (d − j, j) by degree
    e2 = monomials.exponents(4, 2)
    assert e2.tolist() == [[d - j, j] for d in range(5) for j in range(d + 1)]
    assert monomials.index_of((1, 1, 0), 2) == 5


@pytest.mark.parametrize("dim", [2, 3])
def test_values_and_derivatives_against_powers(dim):
    rng = np.random.default_rng(3)
    z = rng.uniform(-1, 1, (7, dim))
    deg = 5
    e = monomials.exponents(deg, dim)
    v = monomials.values(z, deg)
    assert np.allclose(v, np.prod(z[:, None, :] ** e[None], axis=2), rtol=1e-14)
    g = monomials.gradients(z, deg)
    lap = monomials.laplacians(z, deg)
    eps = 1e-6
    for k in range(dim):
        dz = np.zeros(dim)
        dz[k] = eps
        num = (monomials.values(z + dz, deg) - monomials.values(z - dz, deg)) / (2 * eps)
        assert np.allclose(g[:, k], num, atol=1e-8)
    num_lap = sum((monomials.values(z + eps * np.eye(dim)[k] * 1e2, deg)
                   - 2 * v + monomials.values(z - eps * np.eye(dim)[k] * 1e2, deg))
                  / (eps * 1e2) ** 2 for k in range(dim))
    assert np.allclose(lap, num_lap, atol=1e-5)


def _poly(dim, degree, rng):
    """A random polynomial of the degree: (values, gradient, laplacian) callables."""
    e = monomials.exponents(degree, dim)
    a = rng.normal(size=len(e))

    def val(x):
        return monomials.values(x, degree) @ a

    def grad(x):
        return monomials.gradients(x, degree) @ a

    def lap(x):
        return monomials.laplacians(x, degree) @ a

    return val, grad, lap


@pytest.mark.parametrize("dim, degree, k", [(2, 3, 20), (2, 5, 30), (3, 3, 36), (3, 5, 80)])
def test_fit_reproduces_polynomials_of_its_degree(dim, degree, k):
    rng = np.random.default_rng(dim * 10 + degree)
    pts = rng.random((600, dim))
    centres = pts[:40]
    idx, _ = nearest_neighbours(pts, centres, k)
    f = fit(pts, centres, idx, degree)
    assert f.determined.all()
    val, grad, lap = _poly(dim, degree, rng)
    u = val(pts)
    # value at points around each centre
    at = centres[:, None, :] + 0.05 * rng.uniform(-1, 1, (40, 4, dim))
    i, c = f.value(at)
    assert np.abs(np.einsum("qpk,qk->qp", c, u[i]) - val(at)).max() < 1e-10
    i, c = f.laplacian()
    assert np.abs((c * u[i]).sum(axis=1) - lap(centres)).max() < 1e-8 * (
        1 + np.abs(lap(centres)).max())
    i, c = f.gradient()
    assert np.abs(np.einsum("qdk,qk->qd", c, u[i]) - grad(centres)).max() < 1e-9 * (
        1 + np.abs(grad(centres)).max())
    n = rng.normal(size=(40, dim))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    i, c = f.normal_derivative(n)
    assert np.abs((c * u[i]).sum(axis=1) - (n * grad(centres)).sum(axis=1)).max() < 1e-9 * (
        1 + np.abs(grad(centres)).max())
    w = rng.random((40, 4))
    i, c = f.weighted_values(at, w)
    assert np.abs((c * u[i]).sum(axis=1) - (w * val(at)).sum(axis=1)).max() < 1e-10
    # one degree more is not reproduced (the test can fail)
    val1, _, lap1 = _poly(dim, degree + 1, rng)
    i, c = f.laplacian()
    assert np.abs((c * val1(pts)[i]).sum(axis=1) - lap1(centres)).max() > 1e-6


def test_degenerate_neighbourhood_is_flagged():
    # 3D points on a plane do not determine a quadratic in z
    rng = np.random.default_rng(0)
    pts = np.column_stack([rng.random((100, 2)), np.zeros(100)])
    idx, _ = nearest_neighbours(pts, pts[:3], 30)
    f = fit(pts, pts[:3], idx, 2)
    assert not f.determined.any()
    with pytest.raises(ValueError, match="needs at least 20"):
        fit(pts, pts[:3], idx[:, :10], 3)


def test_ties_broken_by_id():
    g = np.stack(np.meshgrid(*[np.arange(5.0)] * 3, indexing="ij"), -1).reshape(-1, 3)
    perm = np.random.default_rng(1).permutation(len(g))
    ids = np.arange(len(g))
    a, _ = nearest_neighbours(g, g[62:63], 10, ids)
    b, _ = nearest_neighbours(g[perm], g[62:63], 10, ids[perm])
    assert ids[a].tolist() == ids[perm][b].tolist()
