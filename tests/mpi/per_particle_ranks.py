"""lsqp and lsqpa (lsq4 settings, MUMPS) through the pipeline on Halton and grid
particles: rank 0 writes u by id and δ of each case as JSON to the file given
(``tests/fit/test_compiled.py``; a file, since a line that long interleaves with the
other ranks' output)."""

from __future__ import annotations

import json
import sys

import numpy as np
from mpi4py import MPI
from mpiresult import report

import sphpetsc
from sphpetsc.geometry.shapes import UnitSquare


def main(path: str) -> None:
    comm = MPI.COMM_WORLD
    out = {}
    for layout in ("halton", "grid"):
        for rule in ("lsqp", "lsqpa"):
            sch = sphpetsc.get_scheme("lsq4", interpolation=rule, solver_options=(
                ("ksp_type", "preonly"), ("pc_type", "lu"),
                ("pc_factor_mat_solver_type", "mumps")))
            parts = sphpetsc.make_particles(comm, UnitSquare(), 700, layout=layout, seed=3)
            sol = sphpetsc.solve(parts, sphpetsc.get_problem("u3"), sch)
            ids = comm.allgather(sol.particles.ids)
            u = comm.allgather(sol.u)
            if comm.rank == 0:
                ids, u = np.concatenate(ids), np.concatenate(u)
                out[f"{layout}:{rule}"] = [u[np.argsort(ids)].tolist(), sol.delta]
    if comm.rank == 0:
        with open(path, "w") as fh:
            json.dump(out, fh)
    report(comm.rank, len(out))


if __name__ == "__main__":
    main(sys.argv[1])
