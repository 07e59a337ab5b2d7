"""The 3D pipeline on any number of ranks (``tests/parallel/test_ranks3d.py``): Halton
particles in the unit cube, the default scheme, GMRES + BoomerAMG to 1e-13; rank 0
saves u by global id to the file given (a RESULT line that long interleaves with the
other ranks'), so that runs on 1–4 ranks can be compared by id."""

from __future__ import annotations

import sys

import numpy as np
from mpi4py import MPI
from mpiresult import report

import sphpetsc
from sphpetsc.geometry.specs import domain_from_spec
from sphpetsc.problems.expressions import problem_from_strings


def main() -> None:
    comm = MPI.COMM_WORLD
    spec, n, scheme, path = sys.argv[1], int(sys.argv[2]), sys.argv[3], sys.argv[4]
    parts = sphpetsc.make_particles(comm, domain_from_spec(spec), n, layout="halton", seed=1)
    problem = problem_from_strings(exact="exp(x)*sin(y)*cos(z) + x*y*z")
    sol = sphpetsc.solve(parts, problem, sphpetsc.get_scheme(scheme),
                         petsc_options={"ksp_rtol": 1e-13})
    p = sol.particles
    ids = comm.gather(p.ids[~p.boundary].tolist(), root=0)
    u = comm.gather(np.asarray(sol.u)[~p.boundary].tolist(), root=0)
    out = {"delta": sol.delta, "dim": int(p.points.shape[1])}
    if comm.rank == 0:
        order = np.argsort(np.concatenate(ids))
        np.save(path, np.stack([np.sort(np.concatenate(ids)), np.concatenate(u)[order]]))
    report(comm.rank, out)


if __name__ == "__main__":
    main()
