"""write_solution on this job's ranks (``tests/io/test_output.py``): rank r writes
``COUNTS[r]`` points with ids in rank order, x = id / total, y = (7 id mod total) / total,
u = sin 3x + y, its rank and a flag x > 0.5 (an empty rank gives untyped empty arrays);
each rank reports the path write_solution returned.

Arguments: PATH COUNT_0 COUNT_1 ... (one count per rank).
"""

from __future__ import annotations

import sys

import numpy as np
from mpi4py import MPI
from mpiresult import report

from sphpetsc.io.output import write_solution


def main() -> None:
    path, counts = sys.argv[1], [int(c) for c in sys.argv[2:]]
    comm = MPI.COMM_WORLD
    rank = comm.Get_rank()
    total = sum(counts)
    start = sum(counts[:rank])
    n = counts[rank]
    ids = np.arange(start, start + n, dtype=np.int64)
    x = ids / total
    y = (ids * 7 % total) / total
    if n == 0:
        # an empty rank may give untyped empty arrays: it takes the types of the others
        pts = np.empty((0, 2))
        data = dict(id=np.array([]), u=np.array([]), rank=np.array([]), flag=np.array([]))
    else:
        pts = np.column_stack([x, y])
        data = dict(id=ids, u=np.sin(3 * x) + y, rank=np.full(n, rank, dtype=np.int32),
                    flag=x > 0.5)
    report(rank, str(write_solution(path, pts, data, comm)))


if __name__ == "__main__":
    main()
