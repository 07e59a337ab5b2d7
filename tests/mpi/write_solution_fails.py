"""write_solution failing on rank 1 only (``tests/io/test_output.py``), by MODE:
``bad_length`` (a field one value too long), ``names_differ`` (a field the others lack)
or ``write_error`` (meshio leaves half a file and raises ENOSPC). Every rank reports
``{"failed", "status"}``: the error it raised, as ``Type: message``, or ``no error``.

Arguments: MODE PATH.
"""

from __future__ import annotations

import sys

import numpy as np
from mpi4py import MPI
from mpiresult import report

from sphpetsc.io import output, vtu


def half_write(path, mesh, **kwargs):
    """meshio.write that runs out of disk half-way."""
    with open(path, "w") as f:
        f.write("<?xml version=")
    raise OSError(28, "No space left on device")


def main() -> None:
    mode, path = sys.argv[1:3]
    comm = MPI.COMM_WORLD
    rank = comm.Get_rank()
    n = 4
    pts = np.random.default_rng(rank).random((n, 2))
    data = dict(id=np.arange(n) + 10 * rank, u=pts[:, 0] + 99.0)
    if rank == 1:
        if mode == "bad_length":
            data["u"] = np.zeros(n + 1)
        elif mode == "names_differ":
            data["extra"] = np.zeros(n)
        elif mode == "write_error":
            vtu.meshio.write = half_write
    try:
        output.write_solution(path, pts, data, comm)
    except Exception as exc:  # every rank must raise; the test reads what
        failed, status = True, f"{type(exc).__name__}: {exc}"
    else:
        failed, status = False, "no error"
    report(rank, {"failed": failed, "status": status})


if __name__ == "__main__":
    main()
