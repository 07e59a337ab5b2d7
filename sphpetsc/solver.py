"""PETSc: the distributed matrix, KSP/PC defaults, the options database, log stages.

The only module that imports petsc4py (besides the CLI, which initialises it).
"""

from __future__ import annotations

import time
from contextlib import contextmanager
from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "DEFAULT_OPTIONS",
    "SolverError",
    "Stages",
    "build_matrix",
    "init_petsc",
    "solve_system",
]

#: Solver defaults, each overridable from the command line (``-ksp_type cg`` …).
#: Right preconditioning: the relative tolerance then applies to the true residual.
DEFAULT_OPTIONS = {
    "ksp_type": "gmres",
    "ksp_pc_side": "right",
    "ksp_rtol": "1e-12",
    "ksp_gmres_restart": "100",
    "ksp_max_it": "1000",
    "pc_type": "hypre",
    "pc_hypre_type": "boomeramg",
    # hypre's own modern defaults instead of PETSc's (Falgout, classical, SOR/Jacobi):
    # 1.6x faster setup + solve on the lsq matrices at 10^6 (docs/amg_tuning.md)
    "pc_hypre_boomeramg_coarsen_type": "HMIS",
    "pc_hypre_boomeramg_interp_type": "ext+i",
    "pc_hypre_boomeramg_P_max": "4",
    "pc_hypre_boomeramg_relax_type_down": "l1-Gauss-Seidel",
    "pc_hypre_boomeramg_relax_type_up": "backward-l1-Gauss-Seidel",
}


class SolverError(RuntimeError):
    """The linear system could not be solved; ``reason`` is PETSc's converged reason
    (``DIVERGED_…``) or ``SINGULAR_MATRIX`` (found before the solve)."""

    def __init__(self, message: str, reason: str = "DIVERGED"):
        super().__init__(message)
        self.reason = reason


def init_petsc(argv: list[str] | None = None):
    """Initialise petsc4py with ``argv`` (PETSc's ``-options``) and return the PETSc module."""
    import sys

    import petsc4py

    if argv is None:
        argv = sys.argv
    petsc4py.init(argv)
    from petsc4py import PETSc

    return PETSc


def _petsc():
    from petsc4py import PETSc

    return PETSc


@dataclass
class Stages:
    """PETSc log stages with wall-clock times (max over ranks, seconds).

    Use as ``with stages("assembly"): ...``; ``times`` keeps the order of first use.
    """

    comm: object
    times: dict = field(default_factory=dict)
    _stages: dict = field(default_factory=dict)

    @contextmanager
    def __call__(self, name: str):
        PETSc = _petsc()
        stage = self._stages.get(name)
        if stage is None:
            stage = self._stages[name] = PETSc.Log.Stage(name)
        stage.push()
        t0 = time.perf_counter()
        try:
            yield
        finally:
            dt = time.perf_counter() - t0
            stage.pop()
            self.times[name] = self.times.get(name, 0.0) + dt

    def reduced(self) -> dict:
        """Stage times, maximum over ranks (collective)."""
        from mpi4py import MPI

        names = list(self.times)
        vals = np.array([self.times[n] for n in names])
        out = np.empty_like(vals)
        self.comm.Allreduce(vals, out, op=MPI.MAX)
        return {n: float(v) for n, v in zip(names, out)}


def build_matrix(comm, own_range: tuple[int, int], n_global: int, indptr: np.ndarray,
                 indices: np.ndarray, data: np.ndarray):
    """An MPIAIJ matrix from this rank's rows in CSR with global column indices.

    One batched insertion: ``createAIJ(csr=...)`` preallocates the diagonal and
    off-diagonal blocks exactly from the CSR, so assembly performs no mallocs.
    """
    PETSc = _petsc()
    nloc = own_range[1] - own_range[0]
    it = PETSc.IntType
    mat = PETSc.Mat().createAIJ(
        size=((nloc, n_global), (nloc, n_global)),
        # copy=False: at 10^6 rows of ~50 entries every needless copy is 200–400 MB
        csr=(indptr.astype(it, copy=False), indices.astype(it, copy=False),
             data.astype(PETSc.ScalarType, copy=False)),
        comm=comm,
    )
    mat.assemble()
    return mat


def _reason_name(reason: int) -> str:
    PETSc = _petsc()
    for name in dir(PETSc.KSP.ConvergedReason):
        if not name.startswith("_") and getattr(PETSc.KSP.ConvergedReason, name) == reason:
            return name
    return str(reason)


@dataclass
class SolveInfo:
    """What the KSP reports."""

    ksp_type: str
    pc_type: str
    iterations: int
    residual_norm: float
    rhs_norm: float
    converged_reason: str
    reason_code: int


def solve_system(mat, rhs: np.ndarray, own_range, n_global: int, stages: Stages,
                 options_prefix: str | None = None):
    """Solve A u = b with KSP (defaults :data:`DEFAULT_OPTIONS`, overridable from the
    options database). Returns this rank's part of u and a :class:`SolveInfo`.

    Raises
    ------
    SolverError
        If the KSP diverged; the message names the reason, iterations and residual, and
        suggests options to try.
    """
    PETSc = _petsc()
    comm = mat.getComm()
    opts = PETSc.Options(options_prefix)
    for key, val in DEFAULT_OPTIONS.items():
        if not opts.hasName(key):
            opts.setValue(key, val)
    b = mat.createVecLeft()
    x = mat.createVecRight()
    b.setArray(rhs)
    x.set(0.0)
    ksp = PETSc.KSP().create(comm=comm)
    if options_prefix:
        ksp.setOptionsPrefix(options_prefix)
    ksp.setOperators(mat)
    ksp.setFromOptions()
    with stages("pc setup"):
        ksp.setUp()
    with stages("solve"):
        ksp.solve(b, x)
    reason = int(ksp.getConvergedReason())
    its = int(ksp.getIterationNumber())
    rnorm = float(ksp.getResidualNorm())
    bnorm = float(b.norm())
    info = SolveInfo(ksp.getType(), ksp.getPC().getType(), its, rnorm, bnorm,
                     _reason_name(reason), reason)
    u = x.getArray().copy()
    for obj in (ksp, x, b):
        obj.destroy()
    if reason < 0:
        raise SolverError(
            f"linear solve diverged: {info.converged_reason} after {its} iterations, residual "
            f"norm {rnorm:.3e} (rhs norm {bnorm:.3e}, ksp {info.ksp_type}, pc {info.pc_type}); "
            "try -ksp_max_it 5000, -ksp_gmres_restart 300, -pc_hypre_boomeramg_strong_threshold "
            "0.5, or a direct solver: -ksp_type preonly -pc_type lu -pc_factor_mat_solver_type "
            "mumps; the paper's rule on scattered particles (scheme 'paper', layouts jitter and "
            "halton) gives an indefinite or singular matrix: use scheme 'robust' or 'lsq'",
            reason=info.converged_reason,
        )
    return u, info
