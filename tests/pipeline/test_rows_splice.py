"""The halo's second attempt merges the rows of the first with the few rebuilt ones
(:func:`sphpetsc.pipeline.rows.merge_rows`): the lean splice gives exactly what
:func:`~sphpetsc.discretisation.stencil.replace_rows` gives, and maps columns in place."""

from __future__ import annotations

import numpy as np
import pytest

from sphpetsc.discretisation.stencil import LocalRows, replace_rows
from sphpetsc.pipeline.rows import petsc_columns, splice_rows


def _rows(rng, m, n_cols, lo=1, hi=9, quality=True):
    counts = rng.integers(lo, hi, size=m)
    indptr = np.zeros(m + 1, dtype=np.int64)
    np.cumsum(counts, out=indptr[1:])
    nnz = int(indptr[-1])
    return LocalRows(np.arange(m), indptr, rng.integers(0, n_cols, nnz).astype(np.int32),
                     rng.normal(size=nnz), rng.normal(size=m), rng.random(m), rng.random(m),
                     rng.random(m),
                     quality=(rng.random(m), rng.random(m)) if quality else None)


@pytest.mark.parametrize("picks", [[0], [5, 6, 7], [0, 13, 39], list(range(40))])
def test_splice_is_replace_rows(picks):
    rng = np.random.default_rng(len(picks))
    base, sub = _rows(rng, 40, 100), _rows(rng, len(picks), 100, lo=0, hi=20)
    pos = np.array(picks)
    want = replace_rows(base, pos, sub)
    got = splice_rows(base, pos, sub)
    for name in ("indptr", "indices", "data", "rhs", "h", "reach", "scale"):
        np.testing.assert_array_equal(getattr(got, name), getattr(want, name), err_msg=name)
    for a, b in zip(got.quality, want.quality):
        np.testing.assert_array_equal(a, b)
    assert got.indices.dtype == np.int32


def test_nothing_to_splice_keeps_the_rows():
    rng = np.random.default_rng(0)
    base = _rows(rng, 10, 30)
    assert splice_rows(base, np.zeros(0, dtype=np.int64), None) is base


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
