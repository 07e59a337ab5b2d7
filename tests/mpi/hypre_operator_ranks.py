"""The default solve of a large system hands A to hypre as hypre's own matrix
(``sphpetsc.petsc.solver.hypre_operator``): here from 1,000 unknowns on, against the AIJ
path, on the same particles. Reports (matrix type after the solve, iterations, u by id, a
second solve's iterations, the safety net's LU on the hypre matrix)."""

from __future__ import annotations

import sys

from mpi4py import MPI
from mpiresult import report

import sphpetsc.petsc.solver as solver
from sphpetsc import api
from sphpetsc.exceptions import SolverError
from sphpetsc.geometry.shapes import UnitSquare
from sphpetsc.pipeline.direct import direct_solve
from sphpetsc.problems.problem import get_problem

comm = MPI.COMM_WORLD
solver.HYPRE_MATRIX_FROM = int(sys.argv[1])
parts = api.make_particles(comm, UnitSquare(), 3000, "halton", 0)
with api.assemble(parts, get_problem("u3")) as system:
    sol = system.solve()
    kind = system.A.getType()
    again = system.solve()
    # another preconditioner after a default solve that gave A to hypre: one clear line
    try:
        system.solve(petsc_options={"ksp_type": "preonly", "pc_type": "lu",
                                    "pc_factor_mat_solver_type": "mumps"})
        refusal = None
    except SolverError as e:
        refusal = [str(e), e.reason]
    after = system.solve()  # the defaults still solve it
    x = system.A.createVecRight()
    lu = direct_solve(system.A, system._stages, system.b, x, RuntimeError("LU failed"))
    lu_u = x.getArray().copy()
    x.destroy()
ids = sol.particles.ids
inner = ~sol.particles.boundary
order = ids.argsort()
order = order[ids[order] % 50 == 0]  # a sample by id: the line stays short
report(comm.rank, {"type": kind, "iterations": sol.iterations, "again": again.iterations,
                   "delta": sol.delta, "ids": sol.particles.ids[order].tolist(),
                   "u": sol.u[order].tolist(), "lu_iterations": lu.iterations,
                   "lu_gap": float(abs(lu_u - sol.u[inner]).max()) if inner.any() else 0.0,
                   "refusal": refusal, "after_gap": float(abs(after.u - sol.u).max())})
