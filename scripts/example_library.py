"""The README's library example, runnable: mpiexec -n 2 python scripts/example_library.py OUT

A user problem (Δu = f with u = exp(x) sin(y), known exactly) on a 2 × 1 rectangle, with
the default scheme; the test suite runs it and checks the printed numbers.
"""

import sys

import numpy as np

from sphpetsc.solver import init_petsc

init_petsc(sys.argv[:1])  # PETSc options would be passed here
from mpi4py import MPI  # noqa: E402

import sphpetsc  # noqa: E402

comm = MPI.COMM_WORLD
domain = sphpetsc.Rectangle(0.0, 0.0, 2.0, 1.0)
problem = sphpetsc.Problem(
    f=lambda x, y: np.zeros_like(x),  # exp(x) sin(y) is harmonic
    g=lambda x, y: np.exp(x) * np.sin(y),
    exact=lambda x, y: np.exp(x) * np.sin(y),
    name="harmonic",
)
parts = sphpetsc.make_particles(comm, domain, 20_000, layout="halton", seed=1)
sol = sphpetsc.solve(comm, domain, problem, sphpetsc.get_scheme("lsq"), parts)
path = sphpetsc.write(sol, sys.argv[1] if len(sys.argv) > 1 else "example-output/")
if comm.rank == 0:
    print(f"delta {sol.info['delta']:.3e} iterations {sol.info['iterations']} output {path}")
