"""check_writable on 2 ranks (``tests/io/test_output.py``): rank 1 checks the read-only
folder RO, rank 0 the writable OK; both must raise. Each rank reports ``Type: message`` of
its error, or None.

Arguments: RO OK.
"""

from __future__ import annotations

import sys

from mpi4py import MPI
from mpiresult import report

from sphpetsc.io import output


def main() -> None:
    ro, ok = sys.argv[1:3]
    comm = MPI.COMM_WORLD
    path = ro if comm.rank == 1 else ok
    try:
        output.check_writable(path + "/", comm)
        error = None
    except Exception as exc:  # the test checks which, on each rank
        error = f"{type(exc).__name__}: {exc}"
    report(comm.rank, error)


if __name__ == "__main__":
    main()
