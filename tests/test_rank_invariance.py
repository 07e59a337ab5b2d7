"""Rank invariance on a rectangle: 1, 2, 3 and 4 ranks agree to 1e-10 by global id.

Every scheme preset (``paper`` on the grid layout only, ``robust`` and ``lsq`` on grid and
halton), read back from the written files (robust on a lattice is a known defect: see
the xfail). The full table with 7 ranks is
``benchmarks/rank_invariance.py`` → ``docs/rank_invariance.md``.
"""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest
from conftest import ROOT

_spec = importlib.util.spec_from_file_location(
    "rank_invariance", ROOT / "benchmarks" / "rank_invariance.py")
rank_invariance = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(rank_invariance)

RANKS = [1, 2, 3, 4]
N = 600


@pytest.fixture(scope="module")
def rows(tmp_path_factory):
    return rank_invariance.compare(rank_invariance.CASES, RANKS, N,
                                   tmp_path_factory.mktemp("ranks"))


def test_every_case_and_rank_count_ran(rows):
    got = {(r["scheme"], r["layout"], r["ranks"]) for r in rows}
    want = {(s, lay, n) for s, lay in rank_invariance.CASES for n in RANKS}
    assert got == want
    assert {s for s, _ in rank_invariance.CASES} == {"paper", "robust", "lsq"}


def test_same_ids_and_values_on_every_rank_count(rows):
    for r in rows:
        assert r["same_ids"], r
        assert r["max_diff"] <= 1e-10, r


def test_same_matrix_and_accuracy_on_every_rank_count(rows):
    for case in rank_invariance.CASES:
        mine = [r for r in rows if (r["scheme"], r["layout"]) == case]
        nnz = np.array([r["nonzeros"] for r in mine])
        if case == ("robust", "grid"):
            # on a lattice, Delaunay triangles are ambiguous (four cocircular points) and
            # quadrature points land on triangle edges: a coefficient that is 0 up to
            # round-off is stored or not depending on the halo, so a few entries differ
            assert np.ptp(nnz) <= 1e-3 * nnz.max(), mine
        else:
            assert np.ptp(nnz) == 0, mine  # the same rows on every rank count
        deltas = np.array([r["delta"] for r in mine])
        assert np.all(np.isfinite(deltas)) and 0 < deltas.min()
        assert np.ptp(deltas) <= 1e-9 * deltas.max() + 1e-12, mine


def test_rank_counts_really_differ(rows):
    """Guard against comparing a run with itself: every rank owned points in the file."""
    for r in rows:
        assert r["ranks_in_file"] == r["ranks"], r
        assert r["points"] > N


@pytest.mark.xfail(strict=True, reason="defect: the Delaunay rule's tie-break on a lattice "
                   "depends on the local point set (see docs/rank_invariance.md)")
def test_robust_on_a_lattice_is_rank_invariant_at_4000(tmp_path):
    """Found by benchmarks/rank_invariance.py: 1 and 2 ranks differ by about 1e-3 here."""
    rows = rank_invariance.compare([("robust", "grid")], [1, 2], 4000, tmp_path)
    assert rows[1]["same_ids"]
    assert rows[1]["max_diff"] <= 1e-10, rows[1]
