"""Reading a particle file on 2 ranks (``tests/geometry/test_geometry_io.py``): each rank
holds its share of the disk's particles of ``GOOD`` (numbered once across ranks), and a
file ``BAD`` with one particle outside the disk fails on every rank with one message.

Arguments: GOOD BAD (``.npy`` files of x, y, boundary flag).
"""

from __future__ import annotations

import sys

import numpy as np
from mpi4py import MPI
from mpiresult import report

from sphpetsc.collective import RankError
from sphpetsc.geometry.shapes import Disk
from sphpetsc.particles.files import read_particles


def main() -> None:
    good, bad = sys.argv[1:3]
    comm = MPI.COMM_WORLD
    p = read_particles(good, domain=Disk(), comm=comm)
    n_total = comm.allreduce(len(p))
    ids = np.concatenate(comm.allgather(p.ids))
    try:
        read_particles(bad, domain=Disk(), comm=comm)
        error = None
    except (ValueError, RankError) as exc:
        error = str(exc)
    report(comm.rank, {"mine": len(p), "total": n_total, "n_interior": p.n_interior,
                       "ids_once": bool(np.array_equal(np.sort(ids), np.arange(n_total))),
                       "error": error})


if __name__ == "__main__":
    main()
