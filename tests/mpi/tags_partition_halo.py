"""Boundary tags through the partition and the halo on this job's ranks
(``tests/geometry/test_boundary_tags.py``): the L shape's Halton particles, each rank
generating its part; the halo's tags, corner tags and normals equal the whole set's by id,
user sets with free-surface flags on rank 0 only keep them through the partition, and the
own particles' point data is written to ``out/`` (read back by the test).

Each rank reports its checks by name (all must be true).
"""

from __future__ import annotations

import numpy as np
from mpi4py import MPI
from mpiresult import report

from sphpetsc.geometry.polygon import LShape
from sphpetsc.io.output import particle_point_data, write_solution
from sphpetsc.parallel import partition as parallel
from sphpetsc.particles.arrays import from_arrays
from sphpetsc.particles.layouts import generate


def main() -> None:
    comm = MPI.COMM_WORLD
    rank, size = comm.Get_rank(), comm.Get_size()
    dom = LShape()
    whole = generate(dom, 900, "halton", seed=3)
    mine = generate(dom, 900, "halton", seed=3, part=(rank, size))
    own, keys = parallel.partition(comm, mine, dom.bounds)
    pidx, rng = parallel.number_unknowns(comm, own)
    local = parallel.exchange_halo(comm, own, keys, pidx, rng, 0.2, dom.bounds)
    lp = local.particles
    where = np.searchsorted(whole.ids, lp.ids)  # whole is in id order
    checks = {"tag_names": lp.tag_names == whole.tag_names,
              "halo_ids_known": bool(np.array_equal(whole.ids[where], lp.ids))}
    for name in ("tags", "corner_tags", "normals"):
        checks[name] = bool(np.array_equal(getattr(lp, name), getattr(whole, name)[where]))
    checks["own_tag_ids"] = bool(np.array_equal(
        local.own.boundary_tag_ids,
        whole.tags[where][:local.n_own][lp.boundary[:local.n_own]]))
    # user sets with free-surface flags on one rank's share only
    inner = whole.interior if rank == 0 else np.empty((0, 2))
    flags = inner[:, 1] > 0.8 if rank == 0 else None
    vals = 1.5 if rank == 0 else None
    user = from_arrays(dom, inner, comm=comm, dirichlet=flags, values=vals)
    uown, _ = parallel.partition(comm, user, dom.bounds)
    got = comm.allgather((uown.ids, uown.dirichlet, uown.dirichlet_values, uown.points))
    ids = np.concatenate([g[0] for g in got])
    dl = np.concatenate([g[1] for g in got])
    pts = np.concatenate([g[3] for g in got])
    checks["user_ids_once"] = bool(np.array_equal(np.sort(ids), np.arange(len(ids))))
    checks["user_flags_kept"] = int(dl.sum()) == int((whole.interior[:, 1] > 0.8).sum())
    checks["user_flags_where_set"] = bool(np.all(pts[dl, 1] > 0.8))
    checks["user_values_kept"] = bool(np.all(np.concatenate([g[2] for g in got])[dl] == 1.5))
    write_solution("out/", own.points, {"id": own.ids, **particle_point_data(own)}, comm)
    report(rank, checks)


if __name__ == "__main__":
    main()
