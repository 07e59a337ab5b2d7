"""The paper's problem on the unit square, in four lines of library.

Δu = f on [0, 1]² with u = sin(2πx) sin(2πy) (the paper's u3), 40,000 Halton particles,
the default scheme. Run it on any number of ranks::

    mpiexec -n 2 python -m mpi4py examples/unit_square.py [OUT]

(``python -m mpi4py`` aborts the whole job if one rank raises, instead of leaving the
others waiting.)
"""

import sys

from mpi4py import MPI

import sphpetsc

comm = MPI.COMM_WORLD
# each rank makes only its block of the particles; they carry comm and domain
parts = sphpetsc.make_particles(comm, sphpetsc.UnitSquare(), 40_000, layout="halton")
sol = sphpetsc.solve(parts, sphpetsc.get_problem("u3"))  # the default scheme
out = sphpetsc.write(sol, sys.argv[1] if len(sys.argv) > 1 else "example-output/")
# every number of the Solution is the same on all ranks: print it once
if comm.rank == 0:
    print(f"delta {sol.delta:.3e}")
    print(f"iterations {sol.iterations}")
    print(f"output {out}")
