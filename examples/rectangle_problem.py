"""Your own problem on a rectangle: Δu = f with u known, f and g from it.

u = exp(x) sin(y) is harmonic (f = 0) on the 2 × 1 rectangle; g = u on ∂D. A
:class:`sphpetsc.Problem` takes three numpy functions of (x, y); ``exact`` is optional and
only gives the error norms.

    mpiexec -n 2 python -m mpi4py examples/rectangle_problem.py
"""

import numpy as np
from mpi4py import MPI

import sphpetsc

comm = MPI.COMM_WORLD
problem = sphpetsc.Problem(
    f=lambda x, y: np.zeros_like(x),
    g=lambda x, y: np.exp(x) * np.sin(y),
    exact=lambda x, y: np.exp(x) * np.sin(y),
    name="harmonic",
)
domain = sphpetsc.Rectangle(0.0, 0.0, 2.0, 1.0)
parts = sphpetsc.make_particles(comm, domain, 20_000, layout="halton", seed=1)
sol = sphpetsc.solve(parts, problem, sphpetsc.get_scheme("lsq"))
if comm.rank == 0:
    print(f"delta {sol.delta:.3e}")
    print(f"l2_error {sol.l2_error:.3e}")
    print(f"iterations {sol.iterations}")
