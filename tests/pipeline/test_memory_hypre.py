"""The memory of A's hand-over to hypre (issue 17, 4·10^6 target): after
:func:`~sphpetsc.petsc.solver.hypre_operator` a rank holds hypre's matrix in place of the
AIJ, and nothing beside it.

PETSc 3.18's in-place AIJ → MATHYPRE conversion sets MAT_SORTED_FULL on the AIJ it
replaces instead of on the new matrix, so the new matrix's assembly re-creates hypre's
per-row auxiliary arrays that nothing uses: measured 364 B a row (5·10^5 rows on 2 ranks:
94 MB per rank of a 632 MB peak; 2·10^6 rows a rank at 4·10^6: about 0.7 GB), resident
for the whole solve. These tests measure the resident set around the conversion and
around :func:`~sphpetsc.pipeline.memory.release_free_memory`.
"""

from __future__ import annotations

import gc

import numpy as np

from sphpetsc.pipeline.memory import current_rss_mb, release_free_memory

#: Interior particles of the system (one rank): from HYPRE_MATRIX_FROM on A goes to hypre.
N = 200_000


def _system():
    """The default scheme's system of the bench's problem on N Halton particles (one rank),
    and a KrylovSolver with its defaults, as :meth:`~sphpetsc.api.LinearSystem.solve`
    makes it."""
    from mpi4py import MPI

    import sphpetsc.api as api
    from sphpetsc.geometry.shapes import UnitSquare
    from sphpetsc.petsc.solver import HYPRE_MATRIX_FROM, KrylovSolver
    from sphpetsc.problems.problem import get_problem

    assert N >= HYPRE_MATRIX_FROM
    parts = api.make_particles(MPI.COMM_SELF, UnitSquare(), N, "halton", 0)
    system = api.assemble(parts, get_problem("u3"))
    defaults = dict(system.discretisation.solver_options or ())
    return system, KrylovSolver(system.A, None, None, defaults)


def test_release_free_memory_returns_freed_heap_blocks():
    # 400 MB in blocks of 64 KB (below glibc's default mmap threshold of 128 KB, which
    # stays fixed once PETSc's start-up has called mallopt: so they come from the heap in
    # any process), every other one freed: resident until trimmed
    blocks = [np.ones(1 << 13) for _ in range(6400)]
    del blocks[::2]
    gc.collect()
    before = current_rss_mb()
    assert release_free_memory()
    freed = before - current_rss_mb()
    del blocks
    assert freed >= 0.0
    # what the heap kept of the 200 MB freed: at most the part that was mapped on its own
    # (glibc returns those at once; the trim gives back the heap's)
    if before > 300.0:
        assert freed > 100.0, (before, freed)


def test_hand_over_to_hypre_keeps_no_auxiliary_rows():
    from sphpetsc.petsc.solver import hypre_operator

    system, solver = _system()
    A, ksp = system.A, solver.ksp
    nnz = int(A.getInfo()["nz_used"])
    aij_mb = nnz * 12 / 2**20  # values and int32 columns
    gc.collect()
    release_free_memory()
    before = current_rss_mb()
    assert hypre_operator(ksp, A) and A.getType() == "hypre"
    release_free_memory()
    grown = current_rss_mb() - before
    # hypre's matrix replaces the AIJ (12 B a nonzero, the same), so what is left is
    # noise; the auxiliary rows were 364 B a row = 0.67 of the AIJ at 45 a row
    assert grown < 0.15 * aij_mb, (grown, aij_mb)
    # the same solve as the AIJ's: lsq4p's 2·10^5 Halton system takes 22-24 iterations
    x = A.createVecRight()
    info = solver.solve(system.b, x)
    assert info.converged_reason.startswith("CONVERGED") and info.iterations <= 30
    x.destroy()
    solver.destroy()
    system.destroy()
