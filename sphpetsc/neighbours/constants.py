"""The neighbour search's tuning constants, in one table.

None of them changes a result: every search certifies its answer against the radius it
actually searched and searches again where the certificate fails. They change how much is
gathered at first, so only the speed. A constant with another value on another path has
another name.
"""

from __future__ import annotations

__all__ = ["BLOCK_BETA", "BLOCK_OCCUPANCY", "CANDIDATE_BETA", "CANDIDATE_OCCUPANCY", "EXTRA",
           "FAR", "MAX_CANDIDATES"]

#: The numpy path (:mod:`sphpetsc.neighbours.candidates`): mean particles per cell.
CANDIDATE_OCCUPANCY = 0.5
#: The numpy path: radius of a centre's candidate disk, the farthest query's offset plus
#: β times the estimated k-th neighbour distance.
CANDIDATE_BETA = 1.2
#: The numpy path: a centre whose candidate disk holds more particles goes to the KD-tree.
MAX_CANDIDATES = 512
#: The numpy path: coordinate of the padding "particle" (d² ≈ 1e300: finite, sorts last).
FAR = 1e150
#: The compiled path (:mod:`sphpetsc.neighbours.compiled`): mean particles per cell.
BLOCK_OCCUPANCY = 1.0
#: The compiled path: first block radius, β times the estimated k-th neighbour distance.
BLOCK_BETA = 1.15
#: The KD-tree search (:mod:`sphpetsc.neighbours.knn`): candidates asked for beyond the k
#: wanted, so that a tie at the k-th distance is settled by id.
EXTRA = 8
