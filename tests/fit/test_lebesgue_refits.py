"""The Lebesgue refits of the per-node fits (issue 17) and the compiled 3D row sums (issue
20): numpy and numba give one answer, and the refits change what they should."""

from __future__ import annotations

import numpy as np
import pytest

from sphpetsc import UnitSquare, get_problem, get_scheme
from sphpetsc.discretisation.stencil import assemble_rows
from sphpetsc.fit.interpolation import make_interpolator
from sphpetsc.fit.per_particle import PerParticleLeastSquares
from sphpetsc.particles.arrays import from_arrays
from sphpetsc.studies.particle_sets import particle_set

pytest.importorskip("numba")


def _random(n: int, seed: int = 3):
    dom = UnitSquare()
    return dom, from_arrays(dom, particle_set("random", dom, n, seed))


def _rows(p, dom, scheme, lebesgue, backend):
    itp = make_interpolator(scheme.interpolation, p.points, p.ids, p.spacing, scheme.degree,
                            scheme.neighbours, bounds=dom.bounds, backend=backend,
                            lebesgue=lebesgue)
    rows = np.flatnonzero(~p.boundary)
    return assemble_rows(p.points, p.boundary, p.ids, rows, dom, get_problem("u3"), scheme,
                         p.spacing, interpolator=itp).to_scipy(len(p.points))


@pytest.mark.parametrize("preset", ["lsq4", "lsq6"])
def test_per_node_lebesgue_refits_one_answer(preset):
    """On uniform random particles some per-node fits have Σ|c| > 20: with the bound their
    rows change (up to 15 %), some grow (wider fits), and the compiled
    whole-row pass and the numpy path give the same rows."""
    dom, p = _random(1500 if preset == "lsq4" else 700)
    scheme = get_scheme(preset)
    free = _rows(p, dom, scheme, np.inf, "numba")
    a = _rows(p, dom, scheme, 20.0, "numba")
    b = _rows(p, dom, scheme, 20.0, "numpy")
    size = abs(a).max(axis=1).toarray()[:, 0]
    tol = 1e-12 if scheme.degree <= 5 else 2e-11
    assert np.all(abs(a - b).max(axis=1).toarray()[:, 0] <= tol * size)
    changed = abs(a - free).max(axis=1).toarray()[:, 0] > 1e-8 * size
    assert 0 < changed.sum() < 0.15 * len(size)
    assert (np.diff(a.indptr) > np.diff(free.indptr))[changed].any()  # wider fits


@pytest.mark.parametrize(("preset", "halton_share"), [("lsq4", 0.1), ("lsq6", 0.2)])
def test_per_node_preset_bounds(preset, halton_share):
    """The presets' own bounds (lsq4 4.5, lsq6 6; schemes.py): numba and numpy give the
    same rows; they touch most rows of uniform random particles (a fit of any of the row's
    nodes refitted) and few of Halton's (measured 89 % / 90 % against 7.7 % / 17 %, the
    Halton ones near the boundary: 1,500 and 700 particles)."""
    from sphpetsc import generate

    n = 1500 if preset == "lsq4" else 700
    dom, p = _random(n)
    scheme = get_scheme(preset)
    assert scheme.lebesgue == {"lsq4": 4.5, "lsq6": 6.0}[preset]
    a = _rows(p, dom, scheme, scheme.lebesgue, "numba")
    b = _rows(p, dom, scheme, scheme.lebesgue, "numpy")
    size = abs(a).max(axis=1).toarray()[:, 0]
    tol = 1e-12 if scheme.degree <= 5 else 2e-11
    assert np.all(abs(a - b).max(axis=1).toarray()[:, 0] <= tol * size)
    for pts, low, high in ((p, 0.5, 1.0), (generate(dom, n, "halton", seed=3), 0.0,
                                           halton_share)):
        free = _rows(pts, dom, scheme, np.inf, "numba")
        bound = _rows(pts, dom, scheme, scheme.lebesgue, "numba")
        size = abs(bound).max(axis=1).toarray()[:, 0]
        changed = (abs(bound - free).max(axis=1).toarray()[:, 0] > 1e-8 * size).mean()
        assert low < changed <= high


@pytest.mark.parametrize("backend", ["numba", "numpy"])
def test_per_node_fit_above_the_bound_is_refitted(backend):
    """A query's fit with Σ|c| above the bound is refitted to ⌈1.5 k⌉ (up to three times),
    one with Σ|c| below it is not; both backends agree to 1e-12."""
    _, p = _random(1500)
    q = np.random.default_rng(1).random((3000, 2)) * 0.96 + 0.02
    kw = dict(degree=5, neighbours=30, backend=backend)
    free = make_interpolator("lsq", p.points, p.ids, p.spacing, **kw)(q)
    bound = make_interpolator("lsq", p.points, p.ids, p.spacing, lebesgue=8.0, **kw)(q)
    other = make_interpolator("lsq", p.points, p.ids, p.spacing, lebesgue=8.0,
                              **{**kw, "backend": "numpy" if backend == "numba" else "numba"})(q)
    leb = np.abs(free.coefficients).sum(axis=1)
    over = leb > 8.0
    assert 0 < over.sum() < len(q) // 4
    width = (bound.coefficients != 0).sum(axis=1)
    assert np.all(width[over] > 30) and np.all(width[~over] <= 30)
    np.testing.assert_array_equal(bound.coefficients[~over][:, :30], free.coefficients[~over])
    np.testing.assert_array_equal(bound.indices, other.indices)
    np.testing.assert_allclose(bound.coefficients, other.coefficients, atol=1e-12)
    assert np.all(np.abs(bound.coefficients[over]).sum(axis=1) < leb[over])


@pytest.mark.parametrize("lebesgue", [20.0, 3.0])
def test_compiled_3d_row_sums_match_numpy(lebesgue):
    """3D per-particle row sums (degree 5, 56 monomials, k = 85): the compiled kernel
    against the numpy reference on uniform random points, to 1e-12 of the row, the same
    neighbours, refits and reach; with a bound of 3 most fits are unsure (their Lebesgue
    constant computed node by node)."""
    from sphpetsc.fit.compiled import CompiledRowSums

    rng = np.random.default_rng(7)
    pts = rng.random((4000, 3))
    ids = np.arange(len(pts))
    centres = pts[(np.abs(pts - 0.5) < 0.3).all(axis=1)][:150]
    h = 2.0 * len(pts) ** (-1 / 3)
    nodes = rng.standard_normal((len(centres), 20, 3))
    nodes *= (0.95 * h * rng.random((len(centres), 20, 1)) ** (1 / 3)
              / np.linalg.norm(nodes, axis=2, keepdims=True))
    q = centres[:, None, :] + nodes
    valid = rng.random((len(centres), 20)) < 0.9
    w = rng.random((len(centres), 20))
    itp = make_interpolator("lsqp", pts, ids, h / 2, 5, 85, backend="numba",
                            lebesgue=lebesgue)
    ref = PerParticleLeastSquares(pts, ids, 5, 85, lebesgue=lebesgue)
    assert type(itp) is CompiledRowSums
    assert type(make_interpolator("lsqp", pts, ids, h / 2, 5, 85, backend="numpy")) \
        is PerParticleLeastSquares
    ia, sa, ra = itp.row_sums(centres, q, valid, w)
    ib, sb, rb = ref.row_sums(centres, q, valid, w)
    assert ia.shape == ib.shape and ia.shape[1] > 85  # some fits refitted
    np.testing.assert_array_equal(ia, ib)
    np.testing.assert_array_equal(ra, rb)
    size = np.abs(sb).max(axis=1, keepdims=True)
    assert np.all(np.abs(sa - sb) <= 1e-12 * size)
