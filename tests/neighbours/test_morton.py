"""sphpetsc.neighbours.morton: the one Z-order of the package, in d dimensions.

The partition decides which rank owns which particle from these keys, and runs are
compared by id across rank counts, so the keys must stay exactly those the partition has
always used: checked here against a bit-by-bit interleaving written out plainly."""

from __future__ import annotations

import numpy as np
import pytest

from sphpetsc.neighbours.morton import (
    compact_bits,
    default_bits,
    morton_keys,
    morton_order,
    spread_bits,
)


def _reference_keys(points, lo, side, bits):
    """The partition's quantisation (cubes of the box's largest side, 2^bits per axis) and
    bit i of axis j at bit i·d + j, one bit at a time."""
    d = points.shape[1]
    scale = (1 << bits) / side
    cells = np.clip(((points - lo) * scale).astype(np.int64), 0, (1 << bits) - 1)
    key = np.zeros(len(points), dtype=np.uint64)
    for i in range(bits):
        for j in range(d):
            bit = (cells[:, j].astype(np.uint64) >> np.uint64(i)) & np.uint64(1)
            key |= bit << np.uint64(i * d + j)
    return key


@pytest.mark.parametrize("d,bounds", [(2, (0.0, 0.0, 1.0, 1.0)), (2, (-1.0, 2.0, 3.0, 2.5)),
                                      (3, (0.0, 0.0, 0.0, 1.0, 2.0, 0.5)), (1, (0.0, 1.0))])
def test_keys_are_the_bitwise_interleaving(d, bounds):
    rng = np.random.default_rng(d)
    b = np.asarray(bounds)
    pts = b[:d] + (b[d:] - b[:d]) * (1.2 * rng.random((20_000, d)) - 0.1)  # some outside
    pts[:4] = b[:d]  # the corners and the far faces exactly
    pts[4:8] = b[d:]
    side = float(np.max(b[d:] - b[:d]))
    bits = default_bits(d)
    assert np.array_equal(morton_keys(pts, bounds), _reference_keys(pts, b[:d], side, bits))


def test_partition_keys_are_these():
    """parallel.partition keys its particles with this function: 21 bits per axis in 2D,
    17 in 3D, cells the cube of the domain box's largest side."""
    from sphpetsc.parallel import partition

    rng = np.random.default_rng(1)
    for d, bounds in ((2, (0, 0, 1, 2)), (3, (0, 0, 0, 1, 1, 1))):
        pts = rng.random((5000, d))
        assert np.array_equal(partition.morton_keys(pts, bounds), morton_keys(pts, bounds))
    assert (default_bits(2), default_bits(3)) == (21, 17)


@pytest.mark.parametrize("d,bits", [(2, 21), (3, 21), (3, 17), (2, 32), (4, 16), (1, 40)])
def test_spread_and_compact_are_inverse(d, bits):
    rng = np.random.default_rng(bits)
    v = rng.integers(0, 2**bits, 10_000, dtype=np.uint64)
    s = spread_bits(v, d, bits)
    assert np.array_equal(compact_bits(s, d, bits), v)
    mask = sum(1 << (i * d) for i in range(bits))
    assert not np.any(s & ~np.uint64(mask))  # only the positions 0, d, 2d, …


def test_order_and_bounds():
    pts = np.array([[0.9, 0.9], [0.1, 0.1], [0.9, 0.1], [0.1, 0.9]])
    assert morton_order(pts).tolist() == [1, 2, 3, 0]
    # ties (one cell) by id, else by position
    same = np.zeros((3, 2))
    assert morton_order(same, ids=np.array([5, 3, 4])).tolist() == [1, 2, 0]
    assert morton_order(same).tolist() == [0, 1, 2]
    with pytest.raises(ValueError, match="bounds of 2-dimensional points must be 4 numbers"):
        morton_keys(pts, (0, 1))
    with pytest.raises(ValueError, match="do not fit in 64 bits"):
        morton_keys(np.zeros((1, 4)), bits=17)
