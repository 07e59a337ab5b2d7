"""The pipeline on 2 ranks, end to end (``tests/pipeline/test_api.py``): assemble, solve
with and without options (none left behind under our prefix), a reused KSP, another
Krylov, a new source with the same g, and the serial reference of the same particles."""

from __future__ import annotations

import numpy as np
from mpi4py import MPI
from mpiresult import report
from petsc4py import PETSc

import sphpetsc
from sphpetsc.discretisation.serial import solve_serial


def main() -> None:
    comm = MPI.COMM_WORLD
    out: dict = {}
    before = PETSc.Options().getAll()
    parts = sphpetsc.make_particles(comm, sphpetsc.UnitSquare(), 3000, layout="halton",
                                    seed=2)
    u4 = sphpetsc.get_problem("u4")
    with sphpetsc.assemble(parts, u4) as system:
        out["size"] = system.A.getSize()
        out["b_norm"] = system.b.norm()
        out["own_rows"] = comm.allgather(system.own_range)
        counts = system.to_dict()
        out["halo"] = [counts["halo_particles"], counts["halo_particles_per_rank"]]
        first = system.solve(petsc_options={"ksp_rtol": 1e-12, "ksp_monitor": None})
        again = system.solve()  # the same KSP, reused
        cg = system.solve(petsc_options={"ksp_type": "bcgs"})
        out["during"] = sorted(PETSc.Options().getAll())
        out["reused_same"] = bool(np.array_equal(first.u, again.u))
        out["bcgs"] = [cg.to_dict()["ksp_type"],
                       comm.allreduce(float(np.abs(cg.u - first.u).max()), op=MPI.MAX)]
        # a new source with the same g: only b changes
        u2 = sphpetsc.get_problem("u2")
        g_same = sphpetsc.Problem(f=u2.f, g=u4.g, exact=None, name="same g")
        system.update_source(g_same)
        upd = system.solve()
        try:
            system.update_source(u2)
        except ValueError as exc:
            out["g_differs"] = str(exc)
    with sphpetsc.assemble(parts, g_same) as fresh:
        direct = fresh.solve()
    out["update_matches"] = comm.allreduce(float(np.abs(upd.u - direct.u).max()), op=MPI.MAX)
    out["after"] = sorted(PETSc.Options().getAll())
    out["before"] = sorted(before)
    out["delta"] = first.delta
    out["summary"] = list(first.to_dict())
    ref = solve_serial(sphpetsc.generate(sphpetsc.UnitSquare(), 3000, "halton", 2), u4)
    out["serial_delta"] = ref.delta
    grid = sphpetsc.make_particles(comm, sphpetsc.UnitSquare(), 900, layout="grid")
    u3, fd5 = sphpetsc.get_problem("u3"), sphpetsc.get_method("fd5")
    par = sphpetsc.solve(grid, u3, fd5)
    out["fd5"] = [par.delta,
                  solve_serial(sphpetsc.generate(sphpetsc.UnitSquare(), 900, "grid"), u3,
                               fd5).delta]
    report(comm.rank, out)


if __name__ == "__main__":
    main()
