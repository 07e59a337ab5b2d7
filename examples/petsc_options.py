"""PETSc options: per solve from the library, and PETSc's own from the command line.

Our KSP and PC read their options under the prefix ``sphpetsc_``; a solve's
``petsc_options`` are put there for that solve and taken out again, so nothing is left in
PETSc's global options database. PETSc's global options (``-log_view`` here) are given
when PETSc is initialised, before the first PETSc import.

    mpiexec -n 2 python -m mpi4py examples/petsc_options.py -log_view
"""

import sys

from sphpetsc.petsc.solver import init_petsc

PETSc = init_petsc(sys.argv)  # -log_view, -options_left, ... from the command line
from mpi4py import MPI  # noqa: E402

import sphpetsc  # noqa: E402

comm = MPI.COMM_WORLD
parts = sphpetsc.make_particles(comm, sphpetsc.UnitSquare(), 20_000)
with sphpetsc.assemble(parts, sphpetsc.get_problem("u4")) as system:
    gmres = system.solve()  # GMRES + BoomerAMG, rtol 1e-12 (solver.DEFAULT_OPTIONS)
    # BiCGStab, same tolerance: the default scheme's error here is 7e-10, and an rtol
    # looser than 1e-12 would show in it (docs/results/rtol/rtol.md measures δ against rtol)
    bcgs = system.solve(petsc_options={"ksp_type": "bcgs", "ksp_rtol": 1e-12})
left = PETSc.Options().getAll()  # what remains in the global database: only -log_view
if comm.rank == 0:
    print(f"gmres iterations {gmres.iterations} delta {gmres.delta:.3e}")
    print(f"bcgs iterations {bcgs.iterations} delta {bcgs.delta:.3e}")
    print(f"options left {sorted(k for k in left if k.startswith('sphpetsc'))}")
