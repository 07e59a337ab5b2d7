"""Graded Halton particles on the L shape, lsq with the local h, through the pipeline:
rank 0 writes the interior ids, u by id, δ and the halo radius as JSON to the file given
(``tests/discretisation/test_smoothing.py``)."""

from __future__ import annotations

import json
import sys
from dataclasses import replace

import numpy as np
from mpi4py import MPI
from mpiresult import report

import sphpetsc
from sphpetsc.geometry.polygon import LShape
from sphpetsc.particles.layouts import generate
from sphpetsc.problems.problem import get_problem


def density(p: np.ndarray) -> np.ndarray:
    return (0.05 / (np.hypot(p[:, 0], p[:, 1]) + 0.05)) ** 2


def main(path: str) -> None:
    comm = MPI.COMM_WORLD
    p = generate(LShape(), 1500, "halton", seed=0, density=density,
                 part=(comm.rank, comm.size))
    sol = sphpetsc.solve(replace(p, comm=comm), get_problem("u3"),
                         sphpetsc.get_scheme("lsq", smoothing="local"))
    inner = ~sol.particles.boundary
    ids = comm.gather(sol.particles.ids[inner])
    u = comm.gather(sol.u[inner])
    if comm.rank == 0:
        ids, u = np.concatenate(ids), np.concatenate(u)
        o = np.argsort(ids)
        with open(path, "w") as fh:
            json.dump([ids[o].tolist(), u[o].tolist(), sol.delta,
                       sol.meta["halo_radius_spacings"]], fh)
    report(comm.rank, int(inner.sum()))


if __name__ == "__main__":
    main(sys.argv[1])
