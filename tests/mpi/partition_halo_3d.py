"""The partition and the halo of 3D points on 2 ranks (``tests/parallel/test_partition_nd.py``):
3,000 points of the unit cube, each rank holding a different unsorted share; each rank
reports what it checked of its own share and of its halo."""

from __future__ import annotations

import numpy as np
from mpi4py import MPI
from mpiresult import report

from sphpetsc.parallel import partition as parallel
from sphpetsc.particles.container import Particles


def main() -> None:
    comm = MPI.COMM_WORLD
    rank, size = comm.Get_rank(), comm.Get_size()
    allp = np.random.default_rng(0).random((3000, 3))
    share = np.arange(3000)[rank::size]
    mine = Particles(allp[share], allp[share, 2] > 0.95, share.astype(np.int64),
                     spacing=0.07, n_interior=3000, n_boundary=0)
    bounds = (0, 0, 0, 1, 1, 1)
    own, keys = parallel.partition(comm, mine, bounds)
    ids = np.concatenate(comm.allgather(own.ids))
    pidx, rng = parallel.number_unknowns(comm, own)
    local = parallel.exchange_halo(comm, own, keys, pidx, rng, 0.1, bounds)
    held = set(local.particles.ids.tolist())
    # every particle within the radius of an own particle must be held
    d = np.linalg.norm(allp[:, None] - own.points[None], axis=-1).min(axis=1)
    need = set(np.flatnonzero(d <= 0.1).tolist())
    report(rank, {
        "dim": own.points.shape[1],
        "keys_sorted": bool(np.all(np.diff(keys.astype(np.int64)) >= 0)),
        "all_ids_once": bool(np.array_equal(np.sort(ids), np.arange(3000))),
        "own_points_kept": bool(np.array_equal(own.points, allp[own.ids])
                                and np.array_equal(own.boundary, allp[own.ids, 2] > 0.95)),
        "needed": len(need), "missing": len(need - held)})


if __name__ == "__main__":
    main()
