"""Morton (Z-order) keys of points in d dimensions, and the order they give.

A key interleaves the bits of the d cell coordinates of a point on a grid of 2^bits cubes
per axis: bit i of axis j is bit i·d + j of the key. Nearby keys are nearby cells, so an
order by key keeps neighbours together (a partition into key ranges, a cache-friendly
order of queries); the key ranges of aligned boxes are contiguous (:func:`compact_bits`
turns a key back into its cell).

The cells are cubes of the box's largest side (square cells keep the curve's boxes square).
The bits are spread with the usual shift-and-mask steps, the masks computed for any d.
"""

from __future__ import annotations

from functools import cache

import numpy as np

__all__ = ["compact_bits", "default_bits", "morton_keys", "morton_order", "spread_bits"]


def default_bits(d: int) -> int:
    """Bits per axis of the default keys: min(21, 53 // d), so that a key (d·bits bits)
    is exact in a float64 too: 21 in 2D (42-bit keys), 17 in 3D (51 bits)."""
    if d < 1:
        raise ValueError(f"Morton keys need points in at least 1 dimension, got {d}")
    return min(21, 53 // d)


@cache
def _masks(d: int, bits: int) -> tuple[tuple[int, int], ...]:
    """(shift, mask) of each spreading step: at step s (a power of two, descending) bit i
    sits at (i // s)·s·d + i % s; the first mask keeps the low ``bits`` bits."""
    if d < 1 or bits < 1 or d * bits > 64:
        raise ValueError(f"Morton keys of {d} axes × {bits} bits do not fit in 64 bits")
    steps = [(0, (1 << bits) - 1)]
    s = 1 << (bits - 1).bit_length()
    while s > 1:
        s //= 2
        mask = 0
        for i in range(bits):
            mask |= 1 << ((i // s) * s * d + i % s)
        steps.append((s * (d - 1), mask))
    return tuple(steps)


def spread_bits(v: np.ndarray, d: int, bits: int) -> np.ndarray:
    """The low ``bits`` bits of v (uint64) moved to positions 0, d, 2d, …

    Examples
    --------
    >>> spread_bits(np.array([0b111], dtype=np.uint64), 2, 3).tolist()
    [21]
    >>> spread_bits(np.array([0b11], dtype=np.uint64), 3, 2).tolist()
    [9]
    """
    steps = _masks(d, bits)
    v = np.asarray(v).astype(np.uint64) & np.uint64(steps[0][1])
    for shift, mask in steps[1:]:
        v = (v | (v << np.uint64(shift))) & np.uint64(mask)
    return v


def compact_bits(v: np.ndarray, d: int, bits: int) -> np.ndarray:
    """Inverse of :func:`spread_bits`: the bits of v at positions 0, d, 2d, … packed.

    Examples
    --------
    >>> compact_bits(np.array([21], dtype=np.uint64), 2, 3).tolist()
    [7]
    """
    steps = _masks(d, bits)
    v = np.asarray(v).astype(np.uint64) & np.uint64(steps[-1][1])
    for t in range(len(steps) - 1, 0, -1):
        v = (v | (v >> np.uint64(steps[t][0]))) & np.uint64(steps[t - 1][1])
    return v


def _cube(points: np.ndarray, bounds) -> tuple[np.ndarray, float]:
    """The lower corner and the side of the cube of the box ``bounds`` (lo…, hi…), by
    default the points' bounding box."""
    d = points.shape[1]
    if bounds is None:
        lo = points.min(axis=0) if len(points) else np.zeros(d)
        hi = points.max(axis=0) if len(points) else np.ones(d)
        side = float(np.max(hi - lo))
        return lo, side if side > 0 else 1.0
    b = np.asarray(bounds, dtype=float)
    if b.shape != (2 * d,):
        raise ValueError(f"bounds of {d}-dimensional points must be {2 * d} numbers (lower "
                         f"corner, then upper), got {tuple(bounds)}")
    return b[:d], float(np.max(b[d:] - b[:d]))


def morton_keys(points: np.ndarray, bounds=None, bits: int | None = None) -> np.ndarray:
    """Z-order keys (uint64) of points (n, d) in the box ``bounds``.

    Parameters
    ----------
    points : ndarray, shape (n, d)
    bounds : sequence of 2·d floats, optional
        (lower corner…, upper corner…) of the box, e.g. (xmin, ymin, xmax, ymax); default
        the points' bounding box. Points outside are clipped to the box's cells.
    bits : int, optional
        Bits per axis; default :func:`default_bits` (21 in 2D, 17 in 3D).

    Returns
    -------
    ndarray of uint64, shape (n,)
        Cell j of axis a is ⌊(x_a − lo_a)·2^bits / side⌋, side the box's largest side.

    Examples
    --------
    >>> morton_keys(np.array([[0.1, 0.1], [0.9, 0.1], [0.1, 0.9]]), (0, 0, 1, 1), 1).tolist()
    [0, 1, 2]
    """
    pts = np.asarray(points, dtype=float)
    if pts.ndim != 2:
        raise ValueError(f"Morton keys need points of shape (n, d), got {pts.shape}")
    d = pts.shape[1]
    bits = default_bits(d) if bits is None else int(bits)
    lo, side = _cube(pts, bounds)
    scale = (1 << bits) / side
    key = np.zeros(len(pts), dtype=np.uint64)
    for j in range(d):
        ij = np.clip(((pts[:, j] - lo[j]) * scale).astype(np.int64), 0, (1 << bits) - 1)
        key |= spread_bits(ij, d, bits) << np.uint64(j)
    return key


def morton_order(points: np.ndarray, bounds=None, bits: int | None = None,
                 ids: np.ndarray | None = None) -> np.ndarray:
    """The permutation of ``points`` along the Z-order curve (:func:`morton_keys`): by key,
    then by ``ids`` (default: by position, a stable sort).

    Examples
    --------
    >>> morton_order(np.array([[0.9, 0.9], [0.1, 0.1], [0.9, 0.1]])).tolist()
    [1, 2, 0]
    """
    keys = morton_keys(points, bounds, bits)
    if ids is None:
        return np.argsort(keys, kind="stable")
    return np.lexsort((np.asarray(ids), keys))
