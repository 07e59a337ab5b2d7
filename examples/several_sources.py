"""Enter the pipeline: assemble once, solve for several sources f with the same g.

``assemble`` returns a :class:`sphpetsc.LinearSystem` holding the PETSc matrix ``A``, the
right-hand side ``b`` and the numbering. A new source term with the same boundary values
changes only ``b`` (``update_source``), so the matrix and the AMG set-up of the first solve
are reused — the situation of a pressure solve whose source changes every step.

    mpiexec -n 2 python -m mpi4py examples/several_sources.py
"""

from mpi4py import MPI

import sphpetsc

comm = MPI.COMM_WORLD
parts = sphpetsc.make_particles(comm, sphpetsc.UnitSquare(), 20_000)


def problem(k: int) -> sphpetsc.Problem:
    """u = x² y² + k·x(1 − x)y(1 − y): the same g = x² y² on ∂D for every k."""
    return sphpetsc.Problem(
        f=lambda x, y: 2 * (x**2 + y**2) - 2 * k * (x * (1 - x) + y * (1 - y)),
        g=lambda x, y: x**2 * y**2,
        exact=lambda x, y: x**2 * y**2 + k * x * (1 - x) * y * (1 - y),
        name=f"k={k}",
    )


with sphpetsc.assemble(parts, problem(0)) as system:
    n = system.A.getSize()[0]  # the PETSc objects are there to use
    for k in range(3):
        system.update_source(problem(k))
        sol = system.solve()  # the KSP (and BoomerAMG's set-up) of the first solve
        if comm.rank == 0:
            print(f"k {k} delta {sol.delta:.3e} iterations {sol.iterations}")
    setups = system.solver.ksp.getPC().getType()
if comm.rank == 0:
    print(f"unknowns {n} pc {setups}")
