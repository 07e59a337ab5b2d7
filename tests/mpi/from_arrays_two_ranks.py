"""from_arrays with a communicator on 2 ranks (``tests/geometry/test_domains.py``): rank 0
passes every interior point of the disk, rank 1 none; then rank 1 alone passes a point
outside the domain, and every rank must raise (rank 1 the ValueError, rank 0 a RankError
naming rank 1), none wait for ever."""

from __future__ import annotations

import numpy as np
from mpi4py import MPI
from mpiresult import report

from sphpetsc.collective import RankError
from sphpetsc.geometry.shapes import Disk
from sphpetsc.particles.arrays import from_arrays
from sphpetsc.particles.layouts import generate


def main() -> None:
    comm = MPI.COMM_WORLD
    dom = Disk()
    ref = generate(dom, 300, "halton", seed=2)
    pts = ref.interior if comm.rank == 0 else np.zeros((0, 2))
    p = from_arrays(dom, pts, comm=comm)
    allids = np.concatenate(comm.allgather(p.ids))
    out = {"same_comm_and_domain": p.comm is comm and p.domain is dom,
           "n_interior": p.n_interior, "n_boundary": p.n_boundary,
           "ref_boundary": ref.n_boundary,
           "ids_once": bool(np.array_equal(np.sort(allids),
                                           np.arange(300 + ref.n_boundary))),
           "own_boundary": int(p.boundary.sum())}
    bad = np.array([[5.0, 5.0]]) if comm.rank == 1 else pts.copy()
    try:
        from_arrays(dom, bad, comm=comm)
        out["raised"] = None
    except RankError as exc:
        out["raised"], out["message"] = "RankError", str(exc)
    except ValueError as exc:
        out["raised"], out["message"] = "ValueError", str(exc)
    report(comm.rank, out)


if __name__ == "__main__":
    main()
