"""The pipeline (sphpetsc.api): assemble → LinearSystem → solve → Solution, PETSc options
under our prefix and nothing left behind, baselines as discretisations, serial == parallel."""

from __future__ import annotations

import json

import pytest
from conftest import run_mpi, run_mpi_json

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

@pytest.mark.mpi
def test_pipeline_on_two_ranks():
    r = run_mpi_json(2, "pipeline_two_ranks", timeout=180)[0]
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

    from sphpetsc.discretisation.quality import check_singular_rows
    from sphpetsc.discretisation.stencil import LocalRows
    from sphpetsc.petsc.solver import SolverError

    rows = LocalRows(rows=np.arange(3), indptr=np.array([0, 2, 2, 2]),
                     indices=np.array([0, 1]), data=np.array([1.0, -0.5]),
                     rhs=np.zeros(3), h=np.ones(3), reach=np.ones(3))
    with pytest.raises(SolverError, match="2 row"):
        check_singular_rows(rows, sphpetsc.get_scheme("lsq"))
    rows.indptr = np.array([0, 1, 2, 2])
    with pytest.raises(SolverError, match="1 row"):
        check_singular_rows(rows, sphpetsc.get_scheme("lsq"))
