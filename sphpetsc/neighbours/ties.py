"""A fixed pseudo-random offset per global id: the tie-break of degenerate geometry.

Cocircular particles make a Delaunay triangulation ambiguous, and Qhull settles such ties
by the order in which it meets the particles; moving every particle by a tiny offset that
depends on its global id alone settles them the same way on any number of ranks.
"""

from __future__ import annotations

import numpy as np

__all__ = ["tiebreak_offsets"]

_GOLDEN = 0x9E3779B97F4A7C15  # splitmix64's increment


def tiebreak_offsets(ids: np.ndarray, dim: int = 2) -> np.ndarray:
    """A fixed pseudo-random offset in [−½, ½)^dim per global id (splitmix64 hash).

    Columns 2j and 2j + 1 are the low and high halves of the (j + 1)-th splitmix64 output
    of the id, so the first two columns do not depend on ``dim``.

    Examples
    --------
    >>> off = tiebreak_offsets(np.arange(3), 3)
    >>> off.shape, bool(np.all(np.abs(off) <= 0.5))
    ((3, 3), True)
    >>> np.array_equal(off[:, :2], tiebreak_offsets(np.arange(3)))
    True
    """
    ids = np.asarray(ids).astype(np.uint64)
    cols = []
    with np.errstate(over="ignore"):
        for j in range((dim + 1) // 2):
            z = ids + np.uint64((_GOLDEN * (j + 1)) % 2**64)
            z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
            z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
            z = z ^ (z >> np.uint64(31))
            cols.append((z & np.uint64(0xFFFFFFFF)).astype(np.float64) / 2.0**32 - 0.5)
            cols.append((z >> np.uint64(32)).astype(np.float64) / 2.0**32 - 0.5)
    return np.column_stack(cols[:dim])
