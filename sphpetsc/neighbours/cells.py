"""The cell index: source particles binned into cubic cells and stored in cell order.

One index serves both searches: the numpy path gathers candidate disks from it
(:mod:`sphpetsc.neighbours.candidates`), the compiled path walks blocks of its cells
(:mod:`sphpetsc.neighbours.compiled`). The cells are numbered row-major, the first axis
fastest, so the cells of one row of a block are contiguous in storage; a summed-area table
of the cell counts gives the particle count of any block of cells in 2^d look-ups, hence a
local estimate of the k-th neighbour distance. The cell size and that estimate decide how
much a search gathers at first, never what it returns: every search checks its answer
against the radius actually searched.
"""

from __future__ import annotations

import itertools
import math
from typing import NamedTuple

import numpy as np

from sphpetsc.neighbours.constants import BLOCK_OCCUPANCY

__all__ = ["CellIndex", "build_cells", "cell_of", "kth_distance"]


class CellIndex(NamedTuple):
    """Source particles binned into cubic cells, stored in cell order (numba reads it as
    it is: a NamedTuple of arrays and numbers)."""

    lo: np.ndarray  #: (d,) lower corner of the cell grid
    cell: float  #: cell side
    shape: np.ndarray  #: (d,) int64, cells per axis (the first axis fastest in cell order)
    start: np.ndarray  #: (cells + 1,) first particle of each cell in the sorted arrays
    points: np.ndarray  #: (n, d) the particles in cell order
    ids: np.ndarray  #: (n,) their global ids
    order: np.ndarray  #: (n,) original index of each sorted particle
    sat: np.ndarray  #: summed-area table of the cell counts, shape (shape[::-1] + 1)
    block: int  #: half-width (cells) of the density block of the first-radius estimate
    slack: float  #: rounding allowance of a certified radius


def build_cells(points: np.ndarray, ids: np.ndarray, k: int = 20,
                occupancy: float = BLOCK_OCCUPANCY) -> CellIndex:
    """Bin source particles into a :class:`CellIndex` (once per source set).

    Parameters
    ----------
    points : ndarray, shape (n, d)
    ids : ndarray of int, shape (n,)
        Global ids (the tie-break at equal distance).
    k : int
        Neighbours wanted (sizes the density block of the first-radius estimate: about
        4k particles at uniform density).
    occupancy : float
        Mean particles per cell; it changes only the speed, never a result.

    Examples
    --------
    >>> c = build_cells(np.array([[0.0, 0.0], [1.0, 1.0], [0.1, 0.0]]), np.arange(3), 1)
    >>> c.shape.tolist(), c.order.tolist()
    ([2, 2], [0, 2, 1])
    """
    points = np.ascontiguousarray(points, dtype=np.float64)
    ids = np.ascontiguousarray(ids, dtype=np.int64)
    n = len(points)
    if points.ndim != 2 or n == 0 or ids.shape != (n,):
        raise ValueError(f"build_cells: need points (n, d) with n > 0 and ids (n,), got "
                         f"{points.shape} and {ids.shape}")
    d = points.shape[1]
    lo, hi = points.min(axis=0), points.max(axis=0)  # NaN and inf reach these
    if not (np.isfinite(lo).all() and np.isfinite(hi).all()):
        raise ValueError("build_cells: particle coordinates must be finite")
    ext = hi - lo
    volume = occupancy
    for e in ext:
        volume *= e
    cell = float(np.sqrt(volume / n) if d == 2 else (volume / n) ** (1.0 / d))
    # never more than O(n) cells, even for particles on a line or in one point
    cell = max(cell, float(ext.max()) / (4.0 * n), 1e-300)
    shape = (ext / cell).astype(np.int64) + 1
    key = np.zeros(n, dtype=np.int64)
    stride = 1
    for a, c in enumerate(_cell_coordinates(points, lo, cell, shape).T):
        key += c * stride
        stride *= int(shape[a])
    order = np.argsort(key, kind="stable")
    counts = np.bincount(key, minlength=stride)
    start = np.zeros(stride + 1, dtype=np.int64)
    np.cumsum(counts, out=start[1:])
    sat = np.zeros(tuple(shape[::-1] + 1))
    table = counts.reshape(tuple(shape[::-1]))
    for axis in range(d):
        table = table.cumsum(axis=axis)
    sat[(slice(1, None),) * d] = table
    # density blocks of (2a + 1)^d cells hold about 4k particles at uniform density
    ratio = k / max(occupancy, 1e-12)
    block = max(1, round(float(np.sqrt(ratio) if d == 2 else ratio ** (1.0 / d))))
    slack = 1e-12 * float(max(np.abs(lo).max(), np.abs(hi).max()) + ext.max())
    return CellIndex(lo, cell, shape, start, points[order], ids[order], order, sat, block,
                     slack)


def _cell_coordinates(p: np.ndarray, lo: np.ndarray, cell: float, shape: np.ndarray
                      ) -> np.ndarray:
    return np.clip(np.floor((p - lo) / cell), 0, shape - 1).astype(np.int64)


def cell_of(cells: CellIndex, p: np.ndarray) -> np.ndarray:
    """The cell coordinates (m, d) of points p (m, d), clipped to the grid."""
    return _cell_coordinates(p, cells.lo, cells.cell, cells.shape)


def kth_distance(cells: CellIndex, c: np.ndarray, k: int) -> np.ndarray:
    """Estimated distance of the k-th nearest particle of each point of ``c`` (m, d), from
    the particle count in the block of (2·block + 1)^d cells around it (inf where the block
    is empty).

    Examples
    --------
    >>> g = np.stack(np.meshgrid(np.arange(10.0), np.arange(10.0)), -1).reshape(-1, 2)
    >>> cells = build_cells(g, np.arange(100), 4, occupancy=1.0)
    >>> kth_distance(cells, np.array([[5.0, 5.0]]), 4).round(2).tolist()
    [1.02]
    """
    d = cells.points.shape[1]
    cc = cell_of(cells, c)
    a = cells.block
    lo = np.clip(cc - a, 0, cells.shape)
    hi = np.clip(cc + a + 1, 0, cells.shape)
    count = np.zeros(len(c))
    # inclusion–exclusion over the block's 2^d corners (the table's axes are reversed)
    for corner in itertools.product((0, 1), repeat=d):
        idx = tuple((hi if up else lo)[:, axis] for axis, up in reversed(list(enumerate(corner))))
        sign = -1.0 if (d - sum(corner)) % 2 else 1.0
        count += sign * cells.sat[idx]
    side = (2 * a + 1) * cells.cell
    with np.errstate(divide="ignore"):
        if d == 2:
            return np.sqrt(k * side**2 / (np.pi * count))
        ball = math.pi ** (d / 2) / math.gamma(d / 2 + 1)  # volume of the unit ball
        return (k * side**d / (ball * count)) ** (1.0 / d)
