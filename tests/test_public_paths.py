"""Public paths that nothing else checks (issue 21.7): wrong argument types, the error
measures' values on one rank and across ranks, update_source on a baseline, a user's
inconsistent shares, the halo radius that does not settle, LinearSystem.solve's ``ksp=``
and ``rhs=``."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from conftest import run_mpi_json
from mpi4py import MPI

import sphpetsc
from sphpetsc.problems import errors

SQ = sphpetsc.UnitSquare()


@pytest.fixture(scope="module")
def parts():
    return sphpetsc.make_particles(MPI.COMM_SELF, SQ, 400, layout="halton", seed=1)


# ---------------------------------------------------------------------------- arguments


def test_solve_names_the_wrong_argument(parts):
    u1 = sphpetsc.get_problem("u1")
    with pytest.raises(ValueError, match=r"^scheme must be a Discretisation from "
                       r"get_method\(\.\.\.\) or None, got str 'lsq'$"):
        sphpetsc.solve(parts, u1, "lsq")
    with pytest.raises(ValueError, match=r"^problem must be a Problem .*got str 'u1'$"):
        sphpetsc.solve(parts, "u1")
    with pytest.raises(ValueError, match=r"^particles must be Particles"):
        sphpetsc.assemble(parts.points, u1)
    with pytest.raises(ValueError, match=r"^preconditioner must be a Discretisation"):
        sphpetsc.assemble(parts, u1, preconditioner="robust")
    # the right types still work, a baseline included
    assert sphpetsc.solve(parts, u1, sphpetsc.get_method("lsq")).delta < 1e-10


# ------------------------------------------------------------------------- error measures


def test_l2_error_by_hand():
    u = np.array([1.0, 2.0, 3.0, 5.0])
    exact = np.array([1.0, 2.5, 3.0, 4.0])
    # sqrt(|D|/N · Σ e²) = sqrt(2/4 · (0.25 + 1)) = sqrt(0.625)
    assert errors.l2_error(u, exact, area=2.0) == pytest.approx(np.sqrt(0.625), rel=1e-15)
    assert errors.l2_error(u, u) == 0.0
    assert errors.l2_error(np.zeros(0), np.zeros(0)) == 0.0
    # δ = max|e| / max|exact| = 1 / 4
    assert errors.delta(u, exact) == pytest.approx(0.25, rel=1e-15)


def test_solution_l2_error_is_the_formula_on_its_own_values(parts):
    sol = sphpetsc.solve(parts, sphpetsc.get_problem("u3"), sphpetsc.get_method("lsq"))
    inner = ~sol.particles.boundary
    e = sol.u[inner] - sol.exact[inner]
    assert sol.l2_error == pytest.approx(np.sqrt(SQ.area * np.sum(e**2) / inner.sum()),
                                         rel=1e-12)
    assert sol.delta == pytest.approx(np.abs(e).max() / np.abs(sol.exact[inner]).max(),
                                      rel=1e-12)




@pytest.mark.mpi
def test_error_measures_across_ranks_equal_the_whole_arrays():
    got = run_mpi_json(3, "error_measures", timeout=120)  # tests/mpi/error_measures.py
    # by hand: errors 0.5, -1, 2 over N = 3: sqrt(3/3 · 5.25); δ = 2 / 3
    for l2, d in got:  # the same number on every rank, the empty one too
        assert l2 == pytest.approx(np.sqrt(5.25), rel=1e-14)
        assert d == pytest.approx(2.0 / 3.0, rel=1e-14)
    ex = np.array([1.0, 2.0, 3.0])
    whole = errors.l2_error(ex + np.array([0.5, -1.0, 2.0]), ex, area=3.0)
    assert whole == pytest.approx(got[0][0], rel=1e-14)


# --------------------------------------------------------------------------- update_source


def test_update_source_on_a_baseline_is_one_clear_error():
    grid = sphpetsc.make_particles(MPI.COMM_SELF, SQ, 400, layout="grid")
    u3 = sphpetsc.get_problem("u3")
    with sphpetsc.assemble(grid, u3, sphpetsc.get_method("p1fem")) as system:
        with pytest.raises(ValueError, match=r"^update_source: not available for p1fem; "
                           "assemble the new problem instead$"):
            system.update_source(sphpetsc.get_problem("u2"))
        assert system.problem is u3  # unchanged


def test_update_source_changes_only_b(parts):
    u2, u4 = sphpetsc.get_problem("u2"), sphpetsc.get_problem("u4")
    same_g = sphpetsc.Problem(f=u2.f, g=u4.g, exact=None, name="u2's f, u4's g")
    with sphpetsc.assemble(parts, same_g, sphpetsc.get_method("lsq")) as fresh:
        want = fresh.b.getArray().copy()
    with sphpetsc.assemble(parts, u4, sphpetsc.get_method("lsq")) as system:
        system.update_source(same_g)
        assert np.abs(system.b.getArray() - want).max() < 1e-12 * np.abs(want).max()


# ----------------------------------------------------------------------- shares, the halo


def test_inconsistent_shares_are_one_clear_error(parts):
    pts = parts.points[~parts.boundary]
    bad = sphpetsc.from_arrays(SQ, pts)
    bad = replace(bad, n_interior=bad.n_interior + 5)  # the metadata's total is wrong
    with pytest.raises(ValueError, match=r"^particles: ranks hold \d+ interior and \d+ "
                       r"boundary particles, but the metadata says \d+ and \d+; pass "
                       "totals= and id_offset= to from_arrays"):
        sphpetsc.assemble(bad, sphpetsc.get_problem("u1"), sphpetsc.get_method("lsq"))




@pytest.mark.mpi
def test_halo_radius_that_never_settles_is_an_error_on_every_rank():
    got = run_mpi_json(2, "halo_never_settles", timeout=120)  # tests/mpi/halo_never_settles.py
    for kind, message in got:  # every rank, the same error
        assert kind == "RuntimeError", got
        assert message.startswith("halo radius did not settle after 6 attempts"), got


# ------------------------------------------------------------------ LinearSystem.solve


def test_solve_with_another_rhs_and_with_our_own_ksp(parts):
    from petsc4py import PETSc

    u3 = sphpetsc.get_problem("u3")
    with sphpetsc.assemble(parts, u3, sphpetsc.get_method("lsq")) as system:
        first = system.solve()
        inner = system.interior_mask
        # rhs = A·v for a known v: the solve must give v back (independent of f and g)
        v = np.sin(3 * parts.points[inner][:, 0]) + parts.points[inner][:, 1] ** 2
        x = system.A.createVecRight()
        x.setArray(v)
        y = system.A.createVecLeft()
        system.A.mult(x, y)
        other = system.solve(rhs=y.getArray().copy())
        got = other.u[inner]
        assert np.abs(got - v).max() < 1e-8 * np.abs(v).max()
        # b itself is unchanged by a solve with another rhs
        assert system.solve().u[inner] == pytest.approx(first.u[inner], abs=1e-12)
        # a KSP of our own: a direct solve, which reports 1 iteration and the same u
        ksp = PETSc.KSP().create(comm=MPI.COMM_SELF)
        ksp.setType("preonly")
        ksp.getPC().setType("lu")
        mine = system.solve(ksp=ksp)
        assert mine.meta.get("ksp_type") == "preonly"
        assert mine.iterations == 1
        assert np.abs(mine.u[inner] - first.u[inner]).max() < 1e-8
