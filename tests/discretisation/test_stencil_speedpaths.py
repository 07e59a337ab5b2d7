"""The fast paths of the least-squares search, fit and row assembly against plain
references: brute-force neighbours (ties by id), np.linalg fits, scipy's COO → CSR.

Each path of the candidate search is forced on purpose: the cell-index candidates, the
KD-tree fallback (a candidate disk too small, or too dense), exact and near ties at the
k-th distance."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
import scipy.sparse as sp
from conftest import ROOT

from sphpetsc import UnitSquare, generate, get_problem, get_scheme
from sphpetsc.discretisation.circle_rules import circle_rule
from sphpetsc.discretisation.stencil import _CsrBuilder, assemble_rows, smoothing_lengths
from sphpetsc.fit.interpolation import Interpolator, LeastSquaresInterpolator
from sphpetsc.fit.monomials import exponents
from sphpetsc.neighbours import constants
from sphpetsc.neighbours.candidates import CandidateSearch

DOM = UnitSquare()


def _reference(points, ids, q, degree, k):
    """Brute force: the k nearest by (d², id) and the normal-equation fit via np.linalg."""
    diff = points[None, :, :] - q[:, None, :]
    d2 = np.sum(diff**2, axis=2)
    order = np.lexsort((np.broadcast_to(ids, d2.shape), d2), axis=-1)[:, :k]
    idx = order
    dk2 = np.take_along_axis(d2, order[:, -1:], axis=1)
    s = np.sqrt(dk2)[..., None]
    z = (points[idx] - q[:, None, :]) / s
    ex = exponents(degree, 2)
    vand = z[..., 0, None] ** ex[:, 0] * z[..., 1, None] ** ex[:, 1]  # (Q, k, nm)
    gram = np.einsum("qka,qkb->qab", vand, vand)
    rhs = np.zeros((len(q), len(ex), 1))
    rhs[:, 0] = 1.0
    sol = np.linalg.solve(gram, rhs)[..., 0]
    return idx, np.einsum("qka,qa->qk", vand, sol), np.sqrt(dk2[:, 0])


def _assert_same(res, ref, tol=1e-11):
    idx, coef, reach = ref
    a = np.argsort(res.indices, axis=1)
    b = np.argsort(idx, axis=1)
    assert np.array_equal(np.take_along_axis(res.indices, a, 1), np.take_along_axis(idx, b, 1))
    ca = np.take_along_axis(res.coefficients, a, 1)
    cb = np.take_along_axis(coef, b, 1)
    dev = np.abs(ca - cb).max(axis=1) / np.abs(cb).max(axis=1)
    assert dev.max() < tol, dev.max()
    assert np.allclose(res.reach, reach, rtol=1e-15, atol=0)


def _quadrature_queries(p, nq=7):
    rows = np.flatnonzero(~p.boundary)
    rule = circle_rule(nq)
    h = smoothing_lengths(p.points[rows], DOM, 2 * p.spacing, rule.rho_max)
    q = p.points[rows][:, None, :] + h[:, None, None] * rule.points[None, 1:]
    valid = DOM.distance(q.reshape(-1, 2)).reshape(q.shape[:2]) > 1e-9 * h[:, None]
    return p.points[rows], q, valid


@pytest.mark.parametrize("layout", ["halton", "grid", "jitter"])
@pytest.mark.parametrize("degree,k", [(1, 5), (2, 12), (3, 20), (4, 30)])
def test_around_matches_brute_force(layout, degree, k):
    p = generate(DOM, 600, layout, seed=5)
    centres, q, valid = _quadrature_queries(p)
    itp = LeastSquaresInterpolator(p.points, p.ids, degree=degree, k=k)
    res = itp.around(centres, q, valid)
    qv = q[valid]
    assert res.indices.shape == (len(qv), k)
    tol = 1e-11 if degree < 4 else 1e-9  # degree 4: cond(VᵀV) up to ~1e8 here
    _assert_same(res, _reference(p.points, p.ids, qv, degree, k), tol)
    # the plain call (each query its own centre) gives the same
    _assert_same(itp(qv), (res.indices, res.coefficients, res.reach), tol)


@pytest.mark.parametrize("layout", ["halton", "grid"])
def test_kdtree_fallback_matches(layout, monkeypatch):
    """A candidate disk that is too small (β → 0) or too dense (cap → 1) sends every query
    to the KD-tree path; the answer is the same."""
    p = generate(DOM, 500, layout, seed=1)
    centres, q, valid = _quadrature_queries(p)
    fast = LeastSquaresInterpolator(p.points, p.ids).around(centres, q, valid)
    calls = []
    orig = CandidateSearch.exact

    def spy(self, qq, k):
        calls.append(len(qq))
        return orig(self, qq, k)

    monkeypatch.setattr(CandidateSearch, "exact", spy)
    for name, value in (("CANDIDATE_BETA", 1e-3), ("MAX_CANDIDATES", 1)):
        with monkeypatch.context() as m:
            m.setattr(constants, name, value)
            calls.clear()
            slow = LeastSquaresInterpolator(p.points, p.ids).around(centres, q, valid)
        assert sum(calls) == int(valid.sum()), name  # every query went the slow way
        _assert_same(slow, (fast.indices, fast.coefficients, fast.reach), 1e-12)


@pytest.mark.parametrize("force_tree", [False, True])
def test_tie_groups_on_the_integer_lattice(force_tree, monkeypatch):
    """Integer coordinates: squared distances are exact, so the ties are exact. k = 15
    falls inside the 8 particles at d² = 5 from the origin; ids decide. With no extra
    neighbours the KD-tree path must widen its query until no tie is left outside."""
    xs, ys = np.meshgrid(np.arange(-6.0, 7.0), np.arange(-6.0, 7.0))
    pts = np.column_stack([xs.ravel(), ys.ravel()])
    q = np.array([[0.0, 0.0], [0.5, 0.0], [0.5, 0.5], [1.0, 2.0]])
    monkeypatch.setattr(constants, "EXTRA", 0)
    if force_tree:
        monkeypatch.setattr(constants, "CANDIDATE_BETA", 1e-3)
    for seed in range(3):
        ids = np.random.default_rng(seed).permutation(len(pts)).astype(np.int64)
        res = LeastSquaresInterpolator(pts, ids, degree=1, k=15)(q)
        _assert_same(res, _reference(pts, ids, q, 1, 15), 1e-12)


def test_ties_at_the_kth_distance_broken_by_id():
    """Exact ties at the k-th distance are settled by the global id; a difference of two
    ulps in d² (equal once the sort key drops its low bits) by the distance itself, at the
    k-th place and just below it (where it decides the scale s = d_k)."""
    rng = np.random.default_rng(0)
    close = 0.1 * rng.random((9, 2)) - 0.05  # 9 particles nearer than 0.25 to q = 0
    ang = np.arange(12.0)
    far = 0.5 * np.column_stack([np.cos(ang), np.sin(ang)])
    q = np.zeros((1, 2))
    up = np.nextafter(0.25, 1.0)  # 0.25 + 1 ulp: d² = 0.0625 + 2 ulps, exactly
    for second in (0.25, up):
        # the 10th and 11th nearest: (0.25, 0) and (0, second)
        pts = np.vstack([close, [[0.25, 0.0], [0.0, second]], far])
        d2 = np.sum(pts**2, axis=1)
        assert (d2[9] == d2[10]) == (second == 0.25)
        for swap in (False, True):
            ids = np.arange(len(pts), dtype=np.int64)
            if swap:
                ids[[9, 10]] = ids[[10, 9]]
            for k in (10, 11):
                res = LeastSquaresInterpolator(pts, ids, degree=1, k=k)(q)
                _assert_same(res, _reference(pts, ids, q, 1, k), 1e-12)
                if k == 11:  # both in: s is the larger distance, exactly
                    assert res.reach[0] == np.sqrt(d2[10])
                    continue
                if second == 0.25:  # a tie: the lower id is in
                    want = 9 if ids[9] < ids[10] else 10
                else:  # the nearer is in, whatever the ids
                    want = 9
                assert want in res.indices[0] and (19 - want) not in res.indices[0]


def test_lsq_collinear_particles_raise():
    x = np.linspace(0.1, 0.9, 50)
    pts = np.column_stack([x, 0.5 + 0 * x])
    itp = LeastSquaresInterpolator(pts, np.arange(50), degree=3, k=20)
    with pytest.raises(ValueError, match="do not determine a degree-3 polynomial"):
        itp(np.array([[0.5, 0.5]]))
    with pytest.raises(ValueError, match="do not determine a degree-3 polynomial"):
        itp.around(pts[:3], pts[:3, None, :] + [[[0.01, 0.0], [0.0, 0.01]]])


def test_dense_cluster_and_far_offset_coordinates():
    """Strongly varying density (a cluster 100× denser) and coordinates far from the
    origin: same answer as brute force."""
    rng = np.random.default_rng(3)
    pts = np.vstack([rng.random((400, 2)), 0.3 + 0.03 * rng.random((400, 2))])
    ids = rng.permutation(len(pts)).astype(np.int64)
    q = np.vstack([0.05 + 0.9 * rng.random((200, 2)), 0.3 + 0.03 * rng.random((100, 2))])
    for shift in (0.0, 1e5):
        res = LeastSquaresInterpolator(pts + shift, ids)(q + shift)
        # queries at the cluster's edge fit badly conditioned systems (Σ|c| ≈ 4e3; the
        # old np.linalg.solve code is as far from the reference), and far from the origin
        # p − q keeps fewer digits: compare the coefficients loosely, the sets exactly
        _assert_same(res, _reference(pts + shift, ids, q + shift, 3, 20), 1e-5)


# ---------------------------------------------------------------------------- assembly


def _coo_reference(cols, vals, pad, scale):
    m, w = cols.shape
    r = np.repeat(np.arange(m), w)
    keep = cols.ravel() != pad
    a = sp.coo_matrix((vals.ravel()[keep], (r[keep], cols.ravel()[keep])),
                      shape=(m, pad)).tocsr()
    a.sum_duplicates()
    if scale is not None:
        a = sp.diags(scale) @ a
    a.sort_indices()
    return a


@pytest.mark.parametrize("scaled", [False, True])
def test_csr_builder_matches_scipy(scaled):
    rng = np.random.default_rng(4)
    pad = 300
    builder = _CsrBuilder(3 * 40)
    ref = []
    for chunk in range(3):
        cols = rng.integers(0, 60, (40, 25)) + 5 * np.arange(40)[:, None]
        cols[rng.random(cols.shape) < 0.2] = pad
        vals = rng.standard_normal(cols.shape)
        vals[cols == pad] = 0.0
        if chunk == 1:  # entries that cancel exactly: dropped after scaling, kept without
            cols[:, 1] = cols[:, 0] = np.arange(40)
            vals[:, 1] = -vals[:, 0]
        scale = rng.random(40) + 0.5 if scaled else None
        builder.add(cols, vals, pad, scale)
        ref.append(_coo_reference(cols, vals, pad, scale))
    indptr, indices, data = builder.finish()
    got = sp.csr_matrix((data, indices, indptr), shape=(120, pad))
    want = sp.vstack(ref, format="csr")
    assert np.array_equal(got.indptr, want.indptr)
    assert np.array_equal(got.indices, want.indices)
    assert np.allclose(got.data, want.data, rtol=1e-14, atol=1e-15)
    assert got.has_sorted_indices


def test_assemble_rows_generic_and_grouped_paths_agree():
    """An interpolator with the protocol's default ``around`` (the valid queries one by
    one, no grouping) gives the same rows."""
    p = generate(DOM, 700, "jitter", seed=6)
    rows = np.flatnonzero(~p.boundary)
    sch = get_scheme("lsq")
    full = LeastSquaresInterpolator(p.points, p.ids)

    class Plain(Interpolator):
        name = "plain"

        def __call__(self, q):
            return full(q)

    args = (p.points, p.boundary, p.ids, rows, DOM, get_problem("u4"), sch, p.spacing)
    a = assemble_rows(*args, interpolator=full)
    b = assemble_rows(*args, interpolator=Plain())
    assert np.array_equal(a.indptr, b.indptr) and np.array_equal(a.indices, b.indices)
    assert np.allclose(a.data, b.data, rtol=1e-12, atol=1e-14)
    assert np.allclose(a.rhs, b.rhs, rtol=1e-12, atol=1e-14)
    assert np.array_equal(a.reach, b.reach)


def test_profile_script_runs_small():
    out = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "profile_stencil.py"),
                          "--particles", "400", "--repeat", "2"],
                         capture_output=True, text=True, timeout=120, check=True).stdout
    for part in ("search", "fit", "assembly", "total", "peak RSS"):
        assert part in out, out


@pytest.mark.parametrize("dim", [2, 3])
def test_compiled_local_spacing_is_the_numpy_reference(dim):
    """The local smoothing length through the compiled kernels (the cell search in 2D,
    the weights and passes of discretisation.compiled_smoothing) carries the numpy
    reference's bits on the same neighbour lists (clumped random points, ids not in
    storage order), and the same values from its own 2D search."""
    pytest.importorskip("numba")
    from sphpetsc.discretisation import smoothing
    from sphpetsc.geometry.solids import Box

    rng = np.random.default_rng(dim)
    n = 3000
    pts = 0.01 + 0.98 * rng.random((n, dim))
    pts[: n // 4] = 0.3 + 0.05 * rng.random((n // 4, dim))  # a clump
    ids = rng.permutation(n)
    dom = UnitSquare() if dim == 2 else Box(0, 0, 0, 1, 1, 1)
    s, reach = smoothing.local_spacing(pts, ids, dom)
    k = smoothing.LOCAL_NEIGHBOURS if dim == 2 else smoothing.LOCAL_NEIGHBOURS_3D
    dist = np.abs(dom.distance(pts))
    for compiled_search in ([True, False] if dim == 2 else [False]):
        nb = smoothing._nearest(pts, ids, k + 1, 1, compiled_search)
        s_ref, reach_ref = smoothing._numpy_spacing(pts, ids, nb, dist, k, smoothing.LOCAL_PASSES)
        np.testing.assert_array_equal(s, s_ref)
        if compiled_search or dim == 3:  # the same lists: the same reach too
            np.testing.assert_array_equal(reach, reach_ref)
    assert np.median(s[: n // 4]) < 0.3 * np.median(s[n // 4:])  # the clump is dense
