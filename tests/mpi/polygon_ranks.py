"""The plate-like polygon with two holes solved on this job's ranks
(``tests/geometry/test_domains.py``): rank 0 writes ``u<ranks>.npy``, u of the interior
particles ordered by global id, into the working folder, for the test to compare across
rank counts; every rank reports its own count of particles."""

from __future__ import annotations

import numpy as np
from mpi4py import MPI
from mpiresult import report

import sphpetsc
from sphpetsc.geometry.polygon import Polygon
from sphpetsc.problems.expressions import problem_from_strings


def main() -> None:
    comm = MPI.COMM_WORLD
    dom = Polygon([(0, 0), (2, 0), (2, 0.8), (1, 0.8), (1, 1.6), (0, 1.6)],
                  [[(0.2, 0.2), (0.5, 0.2), (0.5, 0.5), (0.2, 0.5)],
                   [(1.3, 0.2), (1.7, 0.2), (1.5, 0.55)]])
    prob = problem_from_strings(exact="sin(3*x)*cos(2*y) + x**2")
    parts = sphpetsc.make_particles(comm, dom, 1500, "halton", seed=0)
    sol = sphpetsc.solve(parts, prob, sphpetsc.get_scheme("lsq"),
                         petsc_options={"ksp_rtol": 1e-13})
    own = ~sol.particles.boundary
    ids = np.concatenate(comm.allgather(sol.particles.ids[own]))
    u = np.concatenate(comm.allgather(sol.u[own]))
    if comm.rank == 0:
        np.save(f"u{comm.size}.npy", u[np.argsort(ids)])
    report(comm.rank, int(own.sum()))


if __name__ == "__main__":
    main()
