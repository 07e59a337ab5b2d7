"""A scheme's BoomerAMG defaults reach hypre: a flag given as ``"true"`` (BoomerAMG's
``no_CF``, smoothing in natural order instead of C points then F points) switches the
relaxation order, and the default solve of an lsq4p system still converges to the same
solution in about the same iterations (issue 17: the C/F order costs two passes over A
per smoothing sweep, docs/results/amg_tuning/amg_tuning.md)."""

from __future__ import annotations

import numpy as np
import pytest

from sphpetsc import api
from sphpetsc.geometry.shapes import UnitSquare
from sphpetsc.petsc.solver import KrylovSolver, init_petsc
from sphpetsc.problems.problem import get_problem

NO_CF = "pc_hypre_boomeramg_no_CF"


def _laplacian(n: int):
    PETSc = init_petsc()
    A = PETSc.Mat().createAIJ([n, n], nnz=3, comm=PETSc.COMM_SELF)
    for i in range(n):
        A[i, i] = 2.0
        if i:
            A[i, i - 1] = -1.0
        if i + 1 < n:
            A[i, i + 1] = -1.0
    A.assemble()
    return A


def _view(solver, tmp_path) -> str:
    PETSc = init_petsc()
    path = tmp_path / "pc.txt"
    viewer = PETSc.Viewer().createASCII(str(path), comm=PETSc.COMM_SELF)
    solver.ksp.getPC().view(viewer)
    viewer.destroy()
    return path.read_text()


@pytest.mark.parametrize("defaults, expected", [
    ({}, "Using CF-relaxation"),
    ({NO_CF: "true"}, "Not using CF-relaxation"),
])
def test_flag_default_reaches_boomeramg(tmp_path, defaults, expected):
    A = _laplacian(50)
    solver = KrylovSolver(A, defaults=defaults)
    b, x = A.createVecs()
    b.set(1.0)
    info = solver.solve(b, x)
    text = _view(solver, tmp_path)
    solver.destroy()
    assert info.converged_reason.startswith("CONVERGED")
    other = "Not using CF-relaxation" if expected == "Using CF-relaxation" else None
    assert expected in text and (other is None or other not in text)


def test_caller_option_overrides_the_flag_default(tmp_path):
    A = _laplacian(50)
    solver = KrylovSolver(A, petsc_options={NO_CF: "false"}, defaults={NO_CF: "true"})
    text = _view(solver, tmp_path)
    solver.destroy()
    assert "Using CF-relaxation" in text and "Not using CF-relaxation" not in text


def test_lsq4p_solves_alike_in_either_relaxation_order():
    from mpi4py import MPI

    parts = api.make_particles(MPI.COMM_SELF, UnitSquare(), 3000, "halton", 0)
    scheme = api.get_scheme("lsq4p")
    with api.assemble(parts, get_problem("u3"), scheme) as system:
        base = dict(scheme.solver_options)
        cf = system.solve(petsc_options={**base, NO_CF: "false"})
        u_cf = np.array(cf.u, copy=True)
        nocf = system.solve(petsc_options={**base, NO_CF: "true"})
        u_nocf = np.array(nocf.u, copy=True)
    assert cf.converged_reason.startswith("CONVERGED")
    assert nocf.converged_reason.startswith("CONVERGED")
    # measured 17 / 18 at 2,000 and 18 / 19 at 20,000 Halton particles on 2 ranks
    assert abs(nocf.iterations - cf.iterations) <= 3 and nocf.iterations <= 30
    assert np.max(np.abs(u_cf - u_nocf)) < 1e-8 * max(1.0, np.max(np.abs(u_cf)))
    assert nocf.delta == pytest.approx(cf.delta, rel=1e-3)
