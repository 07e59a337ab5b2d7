"""sphpetsc.neighbours: the cell index and the k-nearest searches (KD-tree, the numpy
path's grouped candidates, the compiled blocks) give the brute-force k nearest by
(d², id), whatever the storage order; the tie-break offsets are fixed per id."""

from __future__ import annotations

import numpy as np
import pytest

from sphpetsc.neighbours.candidates import CandidateSearch
from sphpetsc.neighbours.cells import build_cells, kth_distance
from sphpetsc.neighbours.knn import k_nearest
from sphpetsc.neighbours.ties import tiebreak_offsets


def _brute(points, ids, q, k):
    d2 = np.sum((points[None] - q[:, None]) ** 2, axis=2)
    return np.lexsort((np.broadcast_to(ids, d2.shape), d2), axis=-1)[:, :k]


def _lattice(seed):
    """Integer coordinates: exact distances, so exact ties, settled by the ids."""
    g = np.arange(-5.0, 6.0)
    pts = np.column_stack([np.repeat(g, len(g)), np.tile(g, len(g))])
    ids = np.random.default_rng(seed).permutation(len(pts)).astype(np.int64) * 7
    return pts, ids


@pytest.mark.parametrize("exact", [False, True])
def test_kdtree_ties_by_id(exact):
    q = np.array([[0.0, 0.0], [0.5, 0.0], [0.5, 0.5], [1.0, 2.0]])
    for seed in range(3):
        pts, ids = _lattice(seed)
        # with no extra candidates only the certified search settles a tie beyond the k
        idx, d2, _ = k_nearest(pts, ids, q, 15, extra=0 if exact else 8, exact=exact)
        assert np.array_equal(idx, _brute(pts, ids, q, 15))
        assert np.array_equal(d2, np.sum((pts[idx] - q[:, None]) ** 2, axis=2))


def test_cells_and_density_estimate():
    rng = np.random.default_rng(0)
    for d in (2, 3):
        pts = rng.random((4000, d))
        cells = build_cells(pts, np.arange(4000), 20)
        # every particle once, in cell order (the first axis fastest)
        assert np.array_equal(np.sort(cells.order), np.arange(4000))
        assert np.array_equal(cells.points, pts[cells.order])
        assert cells.start[-1] == 4000 and cells.sat[(-1,) * d] == 4000
        est = kth_distance(cells, pts[:200], 20)
        true = np.sqrt(np.sort(np.sum((pts[None] - pts[:200, None]) ** 2, axis=2), 1)[:, 20])
        assert 0.5 < np.median(est / true) < 2.0  # an estimate: speed only
    with pytest.raises(ValueError, match="must be finite"):
        build_cells(np.array([[0.0, np.nan]]), np.arange(1))


@pytest.mark.parametrize("seed", [0, 1])
def test_grouped_candidates_match_brute_force(seed):
    """The numpy path's search, on exact lattice ties and on clustered particles."""
    pts, ids = _lattice(seed)
    rng = np.random.default_rng(seed)
    more = np.vstack([pts, 0.3 + 0.05 * rng.random((300, 2))])
    more_ids = np.r_[ids, 10_000 + np.arange(300)]
    for p, i in ((pts, ids), (more, more_ids)):
        c = p[rng.choice(len(p), 40, replace=False)] * 0.9
        q = c[:, None, :] + rng.uniform(-0.7, 0.7, (40, 5, 2))
        valid = rng.random((40, 5)) < 0.8
        search = CandidateSearch(p, i, 12)
        rows, idx, px, py, dk = search.grouped(c, q, valid, 12)
        qv = q.reshape(-1, 2)[rows]
        ref = _brute(p, i, qv, 12)
        assert np.array_equal(np.sort(idx, axis=1), np.sort(ref, axis=1))
        assert np.array_equal(px, p[idx, 0] - qv[:, 0, None])
        assert np.array_equal(py, p[idx, 1] - qv[:, 1, None])
        assert np.array_equal(dk, np.sqrt(np.sum((p[ref[:, -1]] - qv) ** 2, axis=1)))


def test_compiled_search_matches_brute_force():
    pytest.importorskip("numba")
    from sphpetsc.fit.compiled import lsq_around

    for seed in range(2):
        pts, ids = _lattice(seed)
        perm = np.random.default_rng(seed).permutation(len(pts))
        q = np.array([[0.0, 0.0], [0.5, 0.5], [-5.0, -5.0], [2.0, 1.0]])
        a = lsq_around(build_cells(pts, ids, 10), 1, 10, q)[0]
        b = lsq_around(build_cells(pts[perm], ids[perm], 10), 1, 10, q)[0]
        assert np.array_equal(a, _brute(pts, ids, q, 10))
        assert np.array_equal(ids[a], ids[perm][b])  # the order is (d², id), not storage


def test_tiebreak_offsets_are_fixed_per_id():
    ids = np.array([0, 1, 2**40, 17])
    off = tiebreak_offsets(ids)
    assert off.shape == (4, 2) and np.all((off >= -0.5) & (off < 0.5))
    assert np.array_equal(tiebreak_offsets(ids[::-1]), off[::-1])
    assert np.array_equal(tiebreak_offsets(ids, 3)[:, :2], off)
    assert len(np.unique(off[:, 0])) == 4
    # the values the Delaunay rule has always used (splitmix64 of id + golden ratio)
    assert off[0].tolist() == pytest.approx([-0.019076485419645905, 0.38331080810166895],
                                            abs=0, rel=1e-15)
