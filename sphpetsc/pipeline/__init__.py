"""The pipeline behind :mod:`sphpetsc.api`: particles → partition → rows → PETSc →
solution, with the memory guard. Knows MPI and PETSc."""
