"""The halo's second attempt merges the rows of the first with the few rebuilt ones
(:func:`sphpetsc.pipeline.rows.merge_rows`), as the poor-row widening does: the one
splice, :func:`~sphpetsc.discretisation.stencil.replace_rows`, gives each row exactly
(against a row-by-row rebuild), and the columns are mapped in place."""

from __future__ import annotations

import numpy as np
import pytest

from sphpetsc.discretisation.stencil import LocalRows, replace_rows
from sphpetsc.pipeline.rows import petsc_columns


def _rows(rng, m, n_cols, lo=1, hi=9, quality=True):
    counts = rng.integers(lo, hi, size=m)
    indptr = np.zeros(m + 1, dtype=np.int64)
    np.cumsum(counts, out=indptr[1:])
    nnz = int(indptr[-1])
    return LocalRows(np.arange(m), indptr, rng.integers(0, n_cols, nnz).astype(np.int32),
                     rng.normal(size=nnz), rng.normal(size=m), rng.random(m), rng.random(m),
                     rng.random(m),
                     quality=(rng.random(m), rng.random(m)) if quality else None)


def _rebuilt(base, pos, sub, which):
    """The expected rows, one by one: row i of ``base``, or row which[k] of ``sub`` at
    pos[k]; per-row arrays alike."""
    take = dict(zip(pos.tolist(), which.tolist()))
    cols, vals, ptr = [], [], [0]
    for i in range(len(base.rows)):
        src, r = (sub, take[i]) if i in take else (base, i)
        a, b = src.indptr[r], src.indptr[r + 1]
        cols += src.indices[a:b].tolist()
        vals += src.data[a:b].tolist()
        ptr.append(len(cols))
    per_row = {name: np.array([getattr(sub if i in take else base, name)[take.get(i, i)]
                               for i in range(len(base.rows))])
               for name in ("rhs", "h", "reach", "scale")}
    quality = tuple(np.array([(sub if i in take else base).quality[q][take.get(i, i)]
                              for i in range(len(base.rows))]) for q in range(2))
    return np.array(ptr), np.array(cols), np.array(vals), per_row, quality


@pytest.mark.parametrize("picks", [[0], [5, 6, 7], [0, 13, 39], list(range(40))])
@pytest.mark.parametrize("subset", [False, True])
def test_replace_rows_gives_each_row(picks, subset):
    rng = np.random.default_rng(len(picks))
    extra = 3 if subset else 0  # sub has rows not used: which picks among them
    base, sub = _rows(rng, 40, 100), _rows(rng, len(picks) + extra, 100, lo=0, hi=20)
    pos = np.array(picks)
    which = (np.sort(rng.choice(len(picks) + extra, len(picks), replace=False)) if subset
             else np.arange(len(picks)))
    got = replace_rows(base, pos, sub, which if subset else None)
    indptr, indices, data, per_row, quality = _rebuilt(base, pos, sub, which)
    np.testing.assert_array_equal(got.indptr, indptr)
    np.testing.assert_array_equal(got.indices, indices)
    np.testing.assert_array_equal(got.data, data)
    for name, want in per_row.items():
        np.testing.assert_array_equal(getattr(got, name), want, err_msg=name)
    for a, b in zip(got.quality, quality):
        np.testing.assert_array_equal(a, b)
    assert got.indices.dtype == np.int32


def test_nothing_to_splice_keeps_the_rows():
    rng = np.random.default_rng(0)
    base = _rows(rng, 10, 30)
    assert replace_rows(base, np.zeros(0, dtype=np.int64), None) is base


def test_columns_are_mapped_in_place_by_chunks(monkeypatch):
    import sphpetsc.pipeline.rows as rows

    monkeypatch.setattr(rows, "COLUMN_CHUNK", 7)  # several chunks
    rng = np.random.default_rng(1)
    table = rng.permutation(1000)
    idx = rng.integers(0, 1000, 100).astype(np.int32)
    want = table[idx]
    out = petsc_columns(table, idx, np.int32)
    assert out is idx and np.array_equal(out, want)
    # another index type: a new array, the input untouched
    idx64 = idx.astype(np.int64)
    out = petsc_columns(table, idx64, np.int32)
    assert out is not idx64 and out.dtype == np.int32
