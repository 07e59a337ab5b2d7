"""The pipeline (sphpetsc.api): assemble → LinearSystem → solve → Solution, PETSc options
under our prefix and nothing left behind, baselines as discretisations, serial == parallel."""

from __future__ import annotations

import json

import pytest
from conftest import run_mpi, run_mpi_code

import sphpetsc
from sphpetsc.api import Solution

#: the JSON summary's keys of version 0.1 (old scripts read them)
SUMMARY_KEYS = [
    "interior_particles", "boundary_particles", "ranks", "layout", "spacing", "solution",
    "scheme", "scheme_parameters", "delta", "l2_error", "ksp_type", "pc_type", "iterations",
    "residual_norm", "relative_residual", "converged_reason", "nonzeros", "mallocs",
    "halo_radius_spacings", "halo_particles", "times", "wall_time", "peak_rss_mb",
    # the row quality and the solver's fallback (only in Solution.meta before)
    "poor_rows", "worst_rows", "solver_fallback",
]

PIPELINE = r"""
import json
import numpy as np
from mpi4py import MPI
from petsc4py import PETSc
import sphpetsc
from sphpetsc.discretisation.serial import solve_serial

comm = MPI.COMM_WORLD
out = {}
before = PETSc.Options().getAll()
parts = sphpetsc.make_particles(comm, sphpetsc.UnitSquare(), 3000, layout="halton", seed=2)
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
    out["bcgs"] = [cg.to_dict()["ksp_type"], comm.allreduce(float(np.abs(cg.u - first.u).max()),
                                                       op=MPI.MAX)]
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
fd5 = sphpetsc.solve(grid, sphpetsc.get_problem("u3"), sphpetsc.get_method("fd5"))
out["fd5"] = [fd5.delta, solve_serial(sphpetsc.generate(sphpetsc.UnitSquare(), 900, "grid"),
                                       sphpetsc.get_problem("u3"),
                                       sphpetsc.get_method("fd5")).delta]
if comm.rank == 0:
    print("RESULT " + json.dumps(out))
"""


def _result(proc) -> dict:
    line = [ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT ")]
    assert line, proc.stdout + proc.stderr
    return json.loads(line[0][len("RESULT "):])


@pytest.mark.mpi
def test_pipeline_on_two_ranks():
    r = _result(run_mpi_code(2, PIPELINE, timeout=180))
    assert r["size"] == [3000, 3000]
    (a0, a1), (b0, b1) = r["own_rows"]  # contiguous rows along the curve, all covered
    assert a0 == 0 and a1 == b0 and b1 == 3000 and abs(a1 - 1500) < 100
    assert r["b_norm"] > 0
    total, per_rank = r["halo"]  # each rank's halo: a strip along the other's key range
    assert len(per_rank) == 2 and sum(per_rank) == total and min(per_rank) > 50
    assert r["reused_same"]
    assert r["bcgs"][0] == "bcgs" and r["bcgs"][1] < 1e-9  # the same u, another Krylov
    # our options are under the prefix during a solve's life only
    assert r["before"] == r["after"] == []
    assert r["during"] == []  # removed right after setFromOptions/solve
    assert r["update_matches"] < 1e-10
    assert "boundary values g differ" in r["g_differs"]
    assert r["delta"] == pytest.approx(r["serial_delta"], rel=1e-6)
    # the default lsq4p on 3000 Halton particles, u4: 7.7e-9 measured at 936e03d (2.8e-8 at
    # fb10e71, 30 neighbours; second order would give ~1e-4); about 3x
    assert r["delta"] < 2.5e-8
    assert r["summary"] == SUMMARY_KEYS
    assert r["fd5"][0] == pytest.approx(r["fd5"][1], rel=1e-6)


@pytest.mark.mpi
def test_cli_solver_options_with_or_without_prefix(tmp_path):
    base = ["-m", "sphpetsc", "--particles", "800", "--no-output", "--quiet",
            "--summary", str(tmp_path / "s.json")]
    for opt in (["-ksp_type", "bcgs"], ["-sphpetsc_ksp_type", "bcgs"]):
        run_mpi(2, [*base, *opt, "-options_left"], timeout=120)
        info = json.loads((tmp_path / "s.json").read_text())
        assert info["ksp_type"] == "bcgs", opt
        assert list(info)[: len(SUMMARY_KEYS)] == SUMMARY_KEYS


def test_particles_need_a_domain():
    parts = sphpetsc.generate(sphpetsc.UnitSquare(), 100)
    from dataclasses import replace

    with pytest.raises(ValueError, match="no domain"):
        sphpetsc.assemble(replace(parts, domain=None), sphpetsc.get_problem("u1"))


def test_get_method_names():
    assert [sphpetsc.get_method(m).name for m in sphpetsc.METHODS] == list(sphpetsc.METHODS)
    with pytest.raises(ValueError, match="method must be one of"):
        sphpetsc.get_method("fd9")


def test_solution_summary_keys():
    parts = sphpetsc.generate(sphpetsc.UnitSquare(), 10)
    sol = Solution(parts, parts.points[:, 0], None, parts.points[:, 0], parts.points[:, 0],
                   parts.ids, meta={k: 0 for k in SUMMARY_KEYS})
    assert list(sol.to_dict()) == SUMMARY_KEYS


def test_zero_row_check_with_empty_last_rows():
    # a rank's last rows empty (found by the long property profile: reduceat IndexError)
    import numpy as np

    from sphpetsc.discretisation.stencil import LocalRows, check_singular_rows
    from sphpetsc.petsc.solver import SolverError

    rows = LocalRows(rows=np.arange(3), indptr=np.array([0, 2, 2, 2]),
                     indices=np.array([0, 1]), data=np.array([1.0, -0.5]),
                     rhs=np.zeros(3), h=np.ones(3), reach=np.ones(3))
    with pytest.raises(SolverError, match="2 row"):
        check_singular_rows(rows, sphpetsc.get_scheme("lsq"))
    rows.indptr = np.array([0, 1, 2, 2])
    with pytest.raises(SolverError, match="1 row"):
        check_singular_rows(rows, sphpetsc.get_scheme("lsq"))
