"""δ and the L2 error over 3 ranks, one of them empty: rank 0 holds the exact values
[1, 2], rank 1 [3], rank 2 nothing; the errors are 0.5, -1 and 2
(``tests/test_public_paths.py``)."""

from __future__ import annotations

import numpy as np
from mpi4py import MPI
from mpiresult import report

from sphpetsc.problems import errors


def main() -> None:
    comm = MPI.COMM_WORLD
    r = comm.rank
    exact = np.array({0: [1.0, 2.0], 1: [3.0]}.get(r, []))
    u = exact + np.array({0: [0.5, -1.0], 1: [2.0]}.get(r, []))
    report(r, [errors.l2_error(u, exact, area=3.0, comm=comm),
               errors.delta(u, exact, comm=comm)])


if __name__ == "__main__":
    main()
