"""PETSc: the distributed matrix, KSP/PC defaults, the options database, log stages.

The only module that imports petsc4py (besides the CLI, which initialises it).
"""

from __future__ import annotations

import contextlib
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Iterator, Mapping

import numpy as np

from sphpetsc.exceptions import SolverError

__all__ = [
    "CONVERSION_TIMES",
    "DEFAULT_OPTIONS",
    "OPTIONS_PREFIX",
    "SINGULAR_OPTIONS",
    "KrylovSolver",
    "SolverError",
    "Stages",
    "attach_null_spaces",
    "build_matrix",
    "diverged_error",
    "gather_entries",
    "hypre_operator",
    "init_petsc",
    "pushed_options",
    "residual_trend",
]

#: The options prefix of our KSP and PC (DOLFINx-style: ``-sphpetsc_ksp_type cg``).
OPTIONS_PREFIX = "sphpetsc_"

#: Solver defaults, each overridable (``petsc_options={"ksp_type": "cg"}`` in the library,
#: ``-ksp_type cg`` or ``-sphpetsc_ksp_type cg`` on the command line).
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
    # 1.6x faster setup + solve on the lsq matrices at 10^6 (docs/results/amg_tuning/amg_tuning.md)
    "pc_hypre_boomeramg_coarsen_type": "HMIS",
    "pc_hypre_boomeramg_interp_type": "ext+i",
    "pc_hypre_boomeramg_P_max": "4",
    "pc_hypre_boomeramg_relax_type_down": "l1-Gauss-Seidel",
    "pc_hypre_boomeramg_relax_type_up": "backward-l1-Gauss-Seidel",
}


#: Defaults added for a singular A (every part of ∂D Neumann, c = 0): no direct solve of
#: the singular coarsest matrix, and the residual of the true (projected) system.
SINGULAR_OPTIONS = {
    "pc_hypre_boomeramg_relax_type_coarse": "l1-Gauss-Seidel",
    "ksp_pc_side": "right",
}

#: Krylov method, iterations and tolerance of the transposed null vector's first solve
#: (BiCGStab + AMG on Aᵀψ = 0 from ψ₀ = 1). b is made compatible with ψ, so ψ's error is
#: the floor of the main solve's residual; and ψ's residual is at round-off long before
#: its error is small in the smooth modes, where Aᵀ is near singular: on the disk, all
#: Neumann, BiCGStab to 1e-13 (‖Aᵀψ‖ 1e-14) left a floor of 5e-12 and 100 iterations at
#: 20,000 particles, 156 at 40,000 (an LU ψ: 49). So ψ is then corrected by δ from
#: GMRES + AMG on Aᵀδ = Aᵀψ (PSI_REFINE_IT iterations, one restart cycle, each time)
#: until ‖δ‖ ≤ PSI_CORRECTION or ‖δ‖ stops halving (round-off), at most
#: PSI_REFINE_CYCLES times. 40,000 on 2 ranks: corrections 2.3e-8, 1.1e-11, 2.2e-12, ψ
#: in 309 iterations (BiCGStab to 1e-13 alone: 385), the main solve 50 (was 156).
PSI_KSP = "bcgs"
PSI_MAX_IT = 1000
PSI_RTOL = 1e-10
PSI_REFINE_IT = 50
PSI_CORRECTION = 1e-11
PSI_REFINE_CYCLES = 4
#: The sizes ‖δ‖ of the corrections of the last ψ, one per cycle (for the measurements).
CORRECTIONS: list[float] = []


#: Residuals of the history quoted in a :class:`SolverError`, and the window (iterations)
#: over which the trend is judged.
LAST_RESIDUALS = 5
TREND_WINDOW = 10
#: Over the window, a residual that fell by less than this fraction counts as stagnating.
STAGNATION = 0.1


def residual_trend(history: np.ndarray, window: int = TREND_WINDOW) -> tuple[str, str]:
    """How a residual history ends: (``growing`` | ``stagnating`` | ``falling`` | ``""``,
    a few words with the factor over the last ``window`` iterations).

    Examples
    --------
    >>> residual_trend(np.array([1.0, 0.5, 0.25]))
    ('falling', 'fell 4x over the last 2 iterations')
    >>> residual_trend(np.array([1.0, 0.99, 0.98]))[0]
    'stagnating'
    """
    h = np.asarray(history, dtype=float)
    h = h[np.isfinite(h)]
    if len(h) < 2 or not h[-1 - min(window, len(h) - 1)] > 0:
        return "", ""
    m = min(window, len(h) - 1)
    ratio = h[-1] / h[-1 - m]
    its = f"the last {m} iteration{'s' if m > 1 else ''}"
    if ratio > 1.0:
        return "growing", f"grew {ratio:.3g}x over {its}"
    if ratio > 1.0 - STAGNATION:
        return "stagnating", f"fell only {100 * (1 - ratio):.2g}% over {its}"
    return "falling", f"fell {1 / ratio:.3g}x over {its}"


#: What to try, by how the residual history ends.
_HINTS = {
    "falling": "still converging: try more iterations, -ksp_max_it 5000 (or a looser "
               "-ksp_rtol)",
    "stagnating": "try -ksp_max_it 5000, -ksp_gmres_restart 300, "
                  "-pc_hypre_boomeramg_strong_threshold 0.5, or a direct solver: -ksp_type "
                  "preonly -pc_type lu -pc_factor_mat_solver_type mumps",
    "growing": "the iteration diverges: the matrix may be indefinite or singular; try a "
               "direct solver (-ksp_type preonly -pc_type lu -pc_factor_mat_solver_type "
               "mumps) or another scheme",
    "": "try -ksp_max_it 5000, -ksp_gmres_restart 300, "
        "-pc_hypre_boomeramg_strong_threshold 0.5, or a direct solver: -ksp_type preonly "
        "-pc_type lu -pc_factor_mat_solver_type mumps",
}
_PAPER_HINT = ("; the paper's rule on scattered particles (scheme 'paper', layouts jitter and "
               "halton) gives an indefinite or singular matrix: use scheme 'robust' or 'lsq'")


def diverged_error(info: SolveInfo, history: np.ndarray) -> SolverError:
    """The one-line :class:`SolverError` of a failed solve: PETSc's reason, the iterations,
    the last residuals of ``history``, their trend and a hint that follows from it."""
    h = np.asarray(history, dtype=float)
    last = tuple(float(v) for v in h[-LAST_RESIDUALS:])
    trend, words = residual_trend(h)
    hint = _HINTS[trend]
    if len(last):
        first = len(h) - len(last)
        hist = (f"; last residuals (iterations {first}-{len(h) - 1}): "
                + ", ".join(f"{v:.3e}" for v in last) + (f", {trend}: {words}" if trend else ""))
    else:
        hist = "; no residual history recorded"
    msg = (f"linear solve diverged: {info.converged_reason} after {info.iterations} "
           f"iterations, residual norm {info.residual_norm:.3e} (rhs norm {info.rhs_norm:.3e}, "
           f"ksp {info.ksp_type}, pc {info.pc_type}){hist}; {hint}{_PAPER_HINT}")
    return SolverError(msg, reason=info.converged_reason, iterations=info.iterations,
                       residuals=last, trend=trend, hint=hint)


def init_petsc(argv: list[str] | None = None):
    """Initialise petsc4py with ``argv`` (PETSc's ``-options``) and return the PETSc module."""
    import sys

    import petsc4py

    if argv is None:
        argv = sys.argv
    petsc4py.init(argv)
    return _petsc()


_MEMORY_RETURNED: list[bool] = []  # allow_returning_memory was called (once per process)


def _petsc():
    from petsc4py import PETSc

    if not _MEMORY_RETURNED:  # loading PETSc stopped freed arrays from going back
        from sphpetsc.pipeline.memory import allow_returning_memory

        _MEMORY_RETURNED.append(allow_returning_memory())
    return PETSc


@dataclass
class Stages:
    """PETSc log stages with wall-clock times (max over ranks, seconds).

    Use as ``with stages("assembly"): ...``; ``times`` keeps the order of first use, and
    ``cpu`` holds this process's CPU time (``time.process_time``) of each stage, which a
    shared machine's load does not inflate.
    """

    comm: object
    times: dict = field(default_factory=dict)
    cpu: dict = field(default_factory=dict)
    _stages: dict = field(default_factory=dict)

    @contextmanager
    def __call__(self, name: str):
        PETSc = _petsc()
        stage = self._stages.get(name)
        if stage is None:
            stage = self._stages[name] = PETSc.Log.Stage(name)
        stage.push()
        t0 = time.perf_counter()
        c0 = time.process_time()
        try:
            yield
        finally:
            dt = time.perf_counter() - t0
            dc = time.process_time() - c0
            stage.pop()
            self.times[name] = self.times.get(name, 0.0) + dt
            self.cpu[name] = self.cpu.get(name, 0.0) + dc

    def increments(self, before: dict, names: tuple[str, ...] = ("pc setup", "solve"),
                   cpu: bool = False) -> dict:
        """What the stages ``names`` added since ``before`` (a copy of :attr:`times`, or of
        :attr:`cpu` with ``cpu=True``), maximum over ranks (collective): the times of one
        solve among several."""
        return self._max(self.local_increments(before, names, cpu))

    def local_increments(self, before: dict, names: tuple[str, ...] = ("pc setup", "solve"),
                         cpu: bool = False) -> dict:
        """:meth:`increments` on this rank alone (no communication)."""
        now = self.cpu if cpu else self.times
        return {n: now.get(n, 0.0) - before.get(n, 0.0) for n in names}

    def reduced(self) -> dict:
        """Stage times, maximum over ranks (collective)."""
        return self._max(self.times)

    def reduced_cpu(self) -> dict:
        """Stage CPU times, maximum over ranks (collective)."""
        return self._max(self.cpu)

    def _max(self, times: dict) -> dict:
        from mpi4py import MPI

        names = list(times)
        vals = np.array([times[n] for n in names], dtype=float)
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


#: From this many unknowns (global) on, the default solve (BoomerAMG on A itself) hands A
#: to hypre as hypre's own matrix (:func:`hypre_operator`): PCHYPRE then uses it as it is
#: instead of keeping a converted copy beside PETSc's AIJ for the whole solve. At 45
#: nonzeros per row (12 B each) that copy is 1.1 GB per 2·10^6 rows
#: (docs/results/bench/bench.md, the memory of each stage).
HYPRE_MATRIX_FROM = 200_000

#: (wall, CPU) seconds of this process's last in-place conversion by :func:`hypre_operator`
#: (for the bench, which counts it in every repeat of a solve: only a first solve pays it).
CONVERSION_TIMES: list[tuple[float, float]] = []


def hypre_operator(ksp, A) -> bool:
    """Make the AIJ matrix ``A``, the operator and preconditioning matrix of ``ksp``, hypre's
    own matrix (MATHYPRE) in place, so BoomerAMG uses it as it is instead of keeping its
    own converted copy beside it; True if done, False when that does not apply: a PC that
    is not BoomerAMG, a separate preconditioning matrix, fewer unknowns than
    :data:`HYPRE_MATRIX_FROM`, or a matrix that is not AIJ (collective).

    GMRES's products are then hypre's ParCSR products (the same entries; the sums agree
    to rounding). MATHYPRE has no ``getValuesCSR``, ``getInfo`` or ``transpose``:
    ``A.convert("aij")`` gives an AIJ copy for those. The in-place conversion is the only
    safe one: a MATHYPRE made as a new matrix still refers to the AIJ's layout, and freeing
    the AIJ then crashes its next ``createVecs``.
    """
    PETSc = _petsc()
    pc = ksp.getPC()
    op, pmat = ksp.getOperators()
    if (pc.getType() != "hypre" or pc.getHYPREType() != "boomeramg"
            or op.handle != pmat.handle or op.handle != A.handle
            or A.getSize()[0] < HYPRE_MATRIX_FROM
            or A.getType() not in (PETSc.Mat.Type.MPIAIJ, PETSc.Mat.Type.SEQAIJ)):
        return False
    t0, c0 = time.perf_counter(), time.process_time()
    A.convert(PETSc.Mat.Type.HYPRE, A)
    # PETSc 3.18's in-place conversion sets MAT_SORTED_FULL on the AIJ it replaces, not
    # on the new matrix, whose assembly then re-creates hypre's per-row auxiliary arrays
    # that nothing uses (364 B a row: 94 MB per rank of 632 at 5·10^5 on 2 ranks, about
    # 0.7 GB per rank at 4·10^6). Setting it and assembling again frees them (the same
    # matrix: lsq4p 5·10^5 takes 24 iterations to the same δ, bit for bit), and the
    # freed heap goes back to the system (tests/pipeline/test_memory_hypre.py)
    A.setOption(PETSc.Mat.Option.SORTED_FULL, True)
    A.assemble()
    from sphpetsc.pipeline.memory import release_free_memory

    release_free_memory()
    ksp.setOperators(A, A)
    CONVERSION_TIMES[:] = [(time.perf_counter() - t0, time.process_time() - c0)]
    return True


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


class _Absent:
    pass


_ABSENT = _Absent()


def _option_name(key: str, prefix: str) -> str:
    name = str(key).lstrip("-")
    return name[len(prefix):] if prefix and name.startswith(prefix) else name


@contextmanager
def pushed_options(values: Mapping[str, object] | None, prefix: str = OPTIONS_PREFIX,
                   keep_existing: bool = False) -> Iterator[None]:
    """Put ``values`` into PETSc's options database under ``prefix`` for the block, then
    take them out again, restoring whatever was there before.

    Parameters
    ----------
    values : mapping of option name (without the dash and prefix) to value
        ``None`` or ``""`` for a flag such as ``ksp_monitor``.
    prefix : str
        Options prefix of the objects that read them.
    keep_existing : bool
        Leave options that are already set (e.g. from the command line) as they are: how
        defaults are pushed.
    """
    PETSc = _petsc()
    opts = PETSc.Options(prefix)
    saved: dict[str, object] = {}
    try:
        for key, val in (values or {}).items():
            name = _option_name(key, prefix)
            present = bool(opts.hasName(name))
            if keep_existing and present:
                continue
            if name not in saved:
                saved[name] = opts.getString(name, None) if present else _ABSENT
            opts.setValue(name, None if val is None or val == "" else str(val))
        yield
    finally:
        for name, old in saved.items():
            if old is _ABSENT:
                opts.delValue(name)
            else:
                opts.setValue(name, old)


class KrylovSolver:
    """A KSP for ``A`` (preconditioned with ``P``, default ``A``) under our options prefix.

    Defaults (:data:`DEFAULT_OPTIONS` and a scheme's own ``defaults``) are pushed under the
    prefix unless already set, then the caller's ``petsc_options`` over them; the KSP reads
    them in ``setFromOptions`` (and, for ``-ksp_view``-like options, in the solve), and they
    are removed again afterwards, so nothing of ours stays in PETSc's global database.

    Parameters
    ----------
    A, P : petsc4py.PETSc.Mat
        Operator and preconditioning matrix.
    petsc_options : mapping, optional
        Options without the leading dash (``{"ksp_type": "cg", "ksp_monitor": None}``); a
        leading ``sphpetsc_`` is accepted and ignored.
    defaults : mapping, optional
        Defaults replacing :data:`DEFAULT_OPTIONS` entries (a scheme's tuned AMG settings).
    ksp : petsc4py.PETSc.KSP, optional
        A KSP of the caller's, used as it is configured (its operators are set).
    prefix : str
        The options prefix (``sphpetsc_``).
    """

    def __init__(self, A, P=None, petsc_options: Mapping[str, object] | None = None,
                 defaults: Mapping[str, object] | None = None, ksp=None,
                 prefix: str = OPTIONS_PREFIX):
        PETSc = _petsc()
        self.own = ksp is None
        self.prefix = prefix
        self.defaults = {**DEFAULT_OPTIONS, **(defaults or {})}
        self.options = dict(petsc_options or {})
        if ksp is None:
            ksp = PETSc.KSP().create(comm=A.getComm())
            ksp.setOptionsPrefix(prefix)
        ksp.setOperators(A, A if P is None else P)
        self.ksp = ksp
        if self.own:
            with self._options():
                ksp.setFromOptions()

    def _options(self):
        if not self.own:
            return contextlib.nullcontext()
        stack = contextlib.ExitStack()
        stack.enter_context(pushed_options(self.defaults, self.prefix, keep_existing=True))
        stack.enter_context(pushed_options(self.options, self.prefix))
        return stack

    def solve(self, b, x, stages: Stages | None = None) -> SolveInfo:
        """Solve A x = b (x is the initial guess); raise :class:`SolverError` on divergence."""
        stages = stages or Stages(self.ksp.getComm())
        ksp = self.ksp
        # the residual history, for the error message of a failed solve (a caller's own
        # KSP keeps whatever history it was given)
        if self.own:
            its_max = min(int(ksp.getTolerances()[3]), 10**6)
            ksp.setConvergenceHistory(length=its_max + 1, reset=True)
        with self._options():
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
        if reason < 0:
            raise diverged_error(info, np.asarray(ksp.getConvergenceHistory(), dtype=float))
        return info

    def destroy(self) -> None:
        if self.own and self.ksp is not None:
            self.ksp.destroy()
        self.ksp = None


def gather_entries(vec, indices: np.ndarray) -> np.ndarray:
    """The entries ``indices`` (global) of a distributed ``vec`` on this rank: a halo
    update (collective, every rank passes its own indices)."""
    PETSc = _petsc()
    idx = np.asarray(indices, dtype=PETSc.IntType)
    iset = PETSc.IS().createGeneral(idx, comm=PETSc.COMM_SELF)
    out = PETSc.Vec().createSeq(len(idx), comm=PETSc.COMM_SELF)
    sc = PETSc.Scatter().create(vec, iset, out, None)
    sc.scatter(vec, out, addv=PETSc.InsertMode.INSERT_VALUES,
               mode=PETSc.ScatterMode.FORWARD)
    vals = out.getArray().copy()
    for obj in (sc, out, iset):
        obj.destroy()
    return vals


def _refine_psi(at, psi, defaults: Mapping[str, object] | None) -> int:
    """Correct ψ (unit norm) in place by δ from Aᵀδ = Aᵀψ until ‖δ‖ ≤
    :data:`PSI_CORRECTION` (see there); the iterations spent."""
    PETSc = _petsc()
    CORRECTIONS.clear()
    ksp = PETSc.KSP().create(comm=at.getComm())
    prefix = OPTIONS_PREFIX + "psi_refine_"
    ksp.setOptionsPrefix(prefix)
    ksp.setOperators(at)
    opts = {**DEFAULT_OPTIONS, **(defaults or {}), **SINGULAR_OPTIONS,
            "ksp_type": "gmres", "ksp_rtol": "1e-6", "ksp_max_it": str(PSI_REFINE_IT),
            "ksp_gmres_restart": str(PSI_REFINE_IT)}
    r, d = at.createVecLeft(), at.createVecRight()
    its, last = 0, np.inf
    with pushed_options(opts, prefix, keep_existing=True):
        ksp.setFromOptions()
        for _ in range(PSI_REFINE_CYCLES):
            at.mult(psi, r)
            d.set(0.0)
            ksp.solve(r, d)  # stops at its iteration limit: the rtol is below round-off
            its += int(ksp.getIterationNumber())
            size = d.norm()
            CORRECTIONS.append(size)
            if size > 0.5 * last:  # no longer falling: round-off, not ψ's error
                break
            psi.axpy(-1.0, d)
            psi.scale(1.0 / psi.norm())
            if size <= PSI_CORRECTION:
                break
            last = size
    for obj in (ksp, r, d):
        obj.destroy()
    return its


def attach_null_spaces(A, defaults: Mapping[str, object] | None = None):
    """Attach the constant null space to a singular ``A`` (A 1 = 0) and its transposed
    null space ψ (Aᵀψ = 0), found by BiCGStab + BoomerAMG on Aᵀ from ψ₀ = 1 with b = 0
    and corrected until its error in the smooth modes is small (collective; see
    :data:`PSI_CORRECTION`).

    Returns
    -------
    (psi, iterations)
        ψ (a PETSc Vec of unit norm, owned by the caller) and the solve's iterations.
    """
    PETSc = _petsc()
    comm = A.getComm()
    A.setNullSpace(PETSc.NullSpace().create(constant=True, comm=comm))
    at = A.transpose(PETSc.Mat())  # a new matrix: transpose() alone works in place
    ksp = PETSc.KSP().create(comm=comm)
    prefix = OPTIONS_PREFIX + "psi_"
    ksp.setOptionsPrefix(prefix)
    ksp.setOperators(at)
    opts = {**DEFAULT_OPTIONS, **(defaults or {}), **SINGULAR_OPTIONS,
            "ksp_type": PSI_KSP, "ksp_rtol": str(PSI_RTOL), "ksp_max_it": str(PSI_MAX_IT)}
    psi = at.createVecRight()
    psi.set(1.0)
    zero = at.createVecLeft()
    zero.set(0.0)
    with pushed_options(opts, prefix, keep_existing=True):
        ksp.setFromOptions()
        ksp.setInitialGuessNonzero(True)
        ksp.solve(zero, psi)
    its = int(ksp.getIterationNumber())
    nrm = psi.norm()
    if not nrm > 0:
        psi.set(1.0)
        nrm = psi.norm()
    psi.scale(1.0 / nrm)
    its += _refine_psi(at, psi, defaults)
    A.setTransposeNullSpace(PETSc.NullSpace().create(vectors=[psi], comm=comm))
    for obj in (ksp, at, zero):
        obj.destroy()
    return psi, its
