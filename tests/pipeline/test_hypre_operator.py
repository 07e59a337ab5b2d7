"""A large system's default solve gives BoomerAMG hypre's own matrix (no second copy of A
beside PETSc's AIJ): the same solution, iterations and reuse as the AIJ path, and a
direct solve still works on it."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import run_mpi_json

from sphpetsc.petsc.solver import HYPRE_MATRIX_FROM


@pytest.mark.mpi
def test_hypre_matrix_solves_as_the_aij_one():
    hyp = run_mpi_json(2, "hypre_operator_ranks", "1000", timeout=180)
    aij = run_mpi_json(2, "hypre_operator_ranks", str(10**9), timeout=180)
    assert [r["type"] for r in hyp] == ["hypre", "hypre"]
    assert [r["type"] for r in aij] == ["mpiaij", "mpiaij"]
    for h, a in zip(hyp, aij):
        assert h["ids"] == a["ids"]
        assert abs(h["iterations"] - a["iterations"]) <= 1 and h["again"] == h["iterations"]
        # the products agree to rounding: the solutions to the solve's tolerance
        assert np.max(np.abs(np.array(h["u"]) - np.array(a["u"]))) < 1e-9
        assert h["delta"] == pytest.approx(a["delta"], rel=1e-4)
        # LU of the hypre matrix (an AIJ copy) gives the Krylov answer
        assert h["lu_iterations"] == 1 and h["lu_gap"] < 1e-8
        # MUMPS after the hypre hand-over: refused in one line, and the defaults still work
        assert h["refusal"][1] == "OPERATOR_IS_HYPRE" and "assemble it again" in h["refusal"][0]
        assert a["refusal"] is None and h["after_gap"] < 1e-9


def test_threshold_is_a_large_system():
    assert 10**5 <= HYPRE_MATRIX_FROM <= 10**6
