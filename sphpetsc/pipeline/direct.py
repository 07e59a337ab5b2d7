"""The direct solves behind a Krylov solve: LU for a small ill-conditioned system, and the
safety net after a failed GMRES + BoomerAMG (PETSc's LU on every rank, or MUMPS where its
memory fits), said in the summary's ``solver_fallback``.

The net is not the fix: the summary keeps the poor-row count either way
(docs/results/properties/ lists the systems that needed it).
"""

from __future__ import annotations

from typing import Any

from sphpetsc.discretisation.quality import SMALL_SYSTEM
from sphpetsc.exceptions import SolverError
from sphpetsc.pipeline.poor_rows import describe_poor

__all__ = ["DIRECT_CONDITION", "direct_solve", "safety_net"]

#: A small system (≤ SMALL_SYSTEM unknowns, whose condition number the dense check
#: measures) above this condition number is solved by LU instead of GMRES: at ksp_rtol 1e-12
#: the Krylov error bound cond · rtol would pass 1e-8.
DIRECT_CONDITION = 1e4


def direct_solve(mat, stages, b, x, failed: Exception, package: str = "petsc") -> Any:
    """Solve ``mat`` x = b by LU: PETSc's own on every rank (PCREDUNDANT, for a small
    system) or MUMPS (distributed); ``failed`` (the Krylov solve's error) is raised if LU
    fails too. Returns the solve's numbers (``SolveInfo``). A hypre matrix (the default
    solve's, :func:`~sphpetsc.petsc.solver.hypre_operator`) is factored as an AIJ copy."""
    from petsc4py import PETSc

    from sphpetsc.petsc.solver import KrylovSolver

    if package == "mumps":
        options = {"ksp_type": "preonly", "pc_type": "lu",
                   "pc_factor_mat_solver_type": "mumps"}
    else:
        options = {"ksp_type": "preonly", "pc_type": "redundant",
                   "redundant_pc_type": "lu"}
    aij = mat.convert(PETSc.Mat.Type.AIJ) if mat.getType() == PETSc.Mat.Type.HYPRE else None
    direct = KrylovSolver(mat if aij is None else aij, mat if aij is None else aij, options)
    try:
        x.set(0.0)
        return direct.solve(b, x, stages)
    except (PETSc.Error, SolverError):
        raise failed from None
    finally:
        direct.destroy()
        if aij is not None:
            aij.destroy()


def safety_net(comm, mat, stages, meta: dict, b, x, exc: SolverError) -> tuple[Any, str]:
    """After our Krylov solve failed with ``exc``: a direct solve where it fits, returned
    with the words of the summary's ``solver_fallback``; else ``exc`` again with the poor
    rows (``meta``'s) named.

    A small system (≤ SMALL_SYSTEM unknowns) is solved by PETSc's own LU on every rank
    (GMRES + BoomerAMG breaks down on rows of negative diagonal that LU solves to 2e-13);
    a larger one by MUMPS where its estimated memory
    (:func:`~sphpetsc.pipeline.memory.direct_solve_mb`) fits in what this machine has free.
    """
    from mpi4py import MPI
    from petsc4py import PETSc

    from sphpetsc.pipeline.memory import available_mb, current_rss_mb, direct_solve_mb

    n = mat.getSize()[0]
    poor = describe_poor(meta, n)
    if n <= SMALL_SYSTEM:
        return direct_solve(mat, stages, b, x, exc), f"direct (LU) after {exc.reason}{poor}"
    if not PETSc.Sys.hasExternalPackage("mumps"):
        why = "no direct solver to fall back on (this PETSc has no MUMPS)"
    else:
        nnz_row = meta.get("nonzeros", 0) / max(n, 1)
        need = direct_solve_mb(n, nnz_row, comm.Get_size())
        free = available_mb()
        # the same decision on every rank (the solve is collective)
        short = comm.allreduce(free is not None
                               and need * comm.Get_size() > 0.9 * free, op=MPI.LOR)
        if not short:
            fallback = f"direct (MUMPS LU) after {exc.reason}{poor}"
            return direct_solve(mat, stages, b, x, exc, "mumps"), fallback
        why = (f"a direct solve (MUMPS) would need about {need / 1024:.2g} GiB per rank "
               f"beside the run's {current_rss_mb() / 1024:.2g} GiB, more than is free")
    raise SolverError(f"{exc}{poor}; {why}", reason=exc.reason,
                      iterations=exc.iterations, residuals=exc.residuals,
                      trend=exc.trend, hint=exc.hint) from None
