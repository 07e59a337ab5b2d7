"""The pipeline, entered at any step: particles → :func:`assemble` → :class:`LinearSystem`
→ :meth:`LinearSystem.solve` → :class:`Solution` → :func:`write`.

    from mpi4py import MPI
    import sphpetsc

    parts = sphpetsc.make_particles(MPI.COMM_WORLD, sphpetsc.UnitSquare(), 100_000)
    system = sphpetsc.assemble(parts, sphpetsc.get_problem("u3"))   # .A, .b, numbering
    sol = system.solve(petsc_options={"ksp_monitor": None})           # a Solution
    sphpetsc.write(sol, "out/solution.pvtu")
    print(sol.delta, sol.iterations)                                  # the same on every rank

or in one call, ``sol = sphpetsc.solve(parts, problem, scheme)``. For a sequence of solves
on moving particles (an ISPH step), move ``system.particles.points`` and call
``system.update_positions(points)`` before the next ``system.solve()``: the partition, the
KSP and, while it holds, the AMG set-up are kept (docs/moving.md). The particles carry their
communicator and domain (like a DOLFINx mesh), so no later call takes them again.

Data flow inside :func:`assemble`: partition along the Morton curve → halo → rows of −Δ_h
(the scheme's stencil, or a baseline's rows) → PETSc MPIAIJ. The halo radius is checked
after the rows are built (every row reports the reach it depended on) and grown if any row
needed more, so the answer never depends on the number of ranks.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from typing import Any, Callable

import numpy as np

from sphpetsc.discretisation.baselines import BASELINES, Baseline
from sphpetsc.discretisation.circle_rules import circle_rule
from sphpetsc.discretisation.schemes import PRESETS, Scheme, get_scheme
from sphpetsc.discretisation.stencil import (
    POOR_ROW_RATIO,
    SMALL_SYSTEM,
    LocalRows,
    assemble_rows,
    check_singular_rows,
    check_small_system,
    replace_rows,
    row_quality,
    scheme_interpolator,
)
from sphpetsc.fit.interpolation import LEAST_SQUARES
from sphpetsc.parallel import partition as parallel
from sphpetsc.parallel.collective import collective_errors
from sphpetsc.particles.core import Particles, find_duplicates, generate
from sphpetsc.pipeline.memory import peak_rss_mb
from sphpetsc.problems import errors
from sphpetsc.problems.problem import Problem

__all__ = [
    "METHODS",
    "LinearSystem",
    "Solution",
    "assemble",
    "get_method",
    "make_particles",
    "solve",
    "write",
]

#: Every discretisation by name: the method's scheme presets, then the baselines.
METHODS = (*PRESETS, *BASELINES)

Discretisation = Any  # a Scheme, or a Baseline (anything with ``local_rows``)


def get_method(name: str, **overrides: Any) -> Discretisation:
    """The scheme preset or baseline called ``name``; ``overrides`` (non-None) replace
    fields of a scheme preset (quadrature, interpolation, kappa, degree, neighbours, …).

    Examples
    --------
    >>> get_method("fd5").name
    'fd5'
    >>> get_method("lsq", kappa=3.0).kappa
    3.0
    """
    if name in BASELINES:
        return Baseline(name)
    if name in PRESETS:
        return get_scheme(name, **overrides)
    raise ValueError(f"method must be one of {list(METHODS)}, got {name!r}")


def make_particles(comm, domain, n: int, layout: str = "halton", seed: int = 0) -> Particles:
    """This rank's block of the particles of :func:`sphpetsc.particles.core.generate`, carrying
    ``comm`` and ``domain`` (collective: a bad argument raises on every rank).

    Every rank makes only its own contiguous block of ids; nothing global is built.
    """
    if isinstance(n, (int, np.integer)) and not isinstance(n, bool) and n > 0:
        _check_scale(comm, int(n), None, get_scheme().name)  # before generating n particles
    with collective_errors(comm):
        parts = generate(domain, n, layout, seed, part=(comm.Get_rank(), comm.Get_size()))
    return replace(parts, comm=comm)


def _comm_of(particles: Particles):
    if particles.comm is not None:
        return particles.comm
    from mpi4py import MPI

    return MPI.COMM_SELF


#: The first halo radius of a least-squares scheme, over the estimate of
#: :func:`_initial_radius`: lsq4p on 20,000 Halton particles reaches 9.4 dx at the median
#: row, 10.9 dx at the 99.9th percentile and 11.7 dx at most, against the estimate's 9.0 dx
#: (so every row was built twice on 2 ranks); a few rows beyond the radius are rebuilt alone.
LSQ_RADIUS_MARGIN = 1.25


def _initial_radius(disc: Discretisation, spacing: float) -> float:
    """A first halo radius: h·ρ_max plus the expected reach of the interpolation rule."""
    if not isinstance(disc, Scheme):
        return 3.0 * spacing
    rule = circle_rule(disc.quadrature)
    h = disc.kappa * spacing * rule.rho_max
    margin = 1.0
    if disc.interpolation in LEAST_SQUARES:
        k = disc.neighbours + 8
        margin = LSQ_RADIUS_MARGIN
    elif disc.interpolation == "nearest3":
        k = 8
    else:
        k = 12
    return margin * (h + 1.5 * np.sqrt(k / np.pi) * spacing + spacing)


# ------------------------------------------------------------------------------- Solution


@dataclass
class Solution:
    """A solved problem, distributed: this rank's own particles and values, and the numbers
    of the solve (the same on every rank).

    Attributes
    ----------
    particles : Particles
        Own particles of this rank (interior and boundary), in curve order.
    u : ndarray
        Values at own particles: the solution at interior ones, g at boundary ones.
    exact : ndarray or None
        The exact solution at own particles, if the problem knows it.
    f, h : ndarray
        f(x_i) and the smoothing length h_i (0 at boundary particles).
    petsc_index : ndarray
        PETSc row of each own interior particle (−1 at boundary particles).
    delta, l2_error : float or None
        δ (max-norm relative error) and the discrete L2 error over all interior particles.
    iterations : int
    converged_reason : str
        PETSc's ``KSPConvergedReason`` name.
    residual_norm : float
        The KSP's final residual norm (true residual: right preconditioning).
    times : dict
        Stage → seconds (maximum over ranks): the assembly's, and this solve's pc setup and
        solve.
    peak_rss_mb : list of float
        Peak resident memory of every rank, MiB.
    meta : dict
        The other summary numbers (counts, scheme, solver, matrix, halo); see :meth:`to_dict`.
    """

    particles: Particles
    u: np.ndarray
    exact: np.ndarray | None
    f: np.ndarray
    h: np.ndarray
    petsc_index: np.ndarray
    delta: float | None = None
    l2_error: float | None = None
    iterations: int = 0
    converged_reason: str = ""
    residual_norm: float = 0.0
    times: dict = field(default_factory=dict)
    peak_rss_mb: list = field(default_factory=list)
    meta: dict = field(default_factory=dict)

    @property
    def comm(self):
        return _comm_of(self.particles)

    @property
    def rank(self) -> int:
        return self.comm.Get_rank()

    def point_data(self) -> dict:
        """Fields for the VTU output."""
        p = self.particles
        data = {
            "u": self.u,
            "f": self.f,
            "h": self.h,
            "rank": np.full(len(p), self.rank, dtype=np.int32),
            "id": p.ids.astype(np.int64),
            "boundary": p.boundary.astype(np.uint8),
        }
        if self.exact is not None:
            data["u_exact"] = self.exact
            data["error"] = self.u - self.exact
        return data

    def to_dict(self) -> dict:
        """The JSON summary (the keys of earlier versions, in their order)."""
        m = self.meta
        head = {k: m[k] for k in ("interior_particles", "boundary_particles", "ranks",
                                  "layout", "spacing", "solution", "scheme",
                                  "scheme_parameters") if k in m}
        return {
            **head,
            "delta": self.delta,
            "l2_error": self.l2_error,
            "ksp_type": m.get("ksp_type"),
            "pc_type": m.get("pc_type"),
            "iterations": self.iterations,
            "residual_norm": self.residual_norm,
            "relative_residual": m.get("relative_residual"),
            "converged_reason": self.converged_reason,
            **{k: m[k] for k in ("nonzeros", "mallocs", "halo_radius_spacings",
                                 "halo_particles") if k in m},
            "times": dict(self.times),
            "wall_time": m.get("wall_time"),
            "peak_rss_mb": list(self.peak_rss_mb),
        }

    @property
    def info(self) -> dict:
        """The summary as a dict (:meth:`to_dict`)."""
        return self.to_dict()

    def summary(self) -> dict:
        return self.to_dict()


# --------------------------------------------------------------------------- LinearSystem


#: A small system (≤ SMALL_SYSTEM unknowns, whose condition number the dense check
#: measures) above this condition number is solved by LU instead of GMRES: at ksp_rtol 1e-12
#: the Krylov error bound cond · rtol would pass 1e-8.
DIRECT_CONDITION = 1e4


@dataclass
class LinearSystem:
    """The assembled system A u = b of one problem on distributed particles.

    Made by :func:`assemble`; the DOLFINx ``LinearProblem`` of this package. Solve it with
    :meth:`solve` (several times, with other options or right-hand sides, if you like),
    and free its PETSc objects with :meth:`destroy` (or use it in a ``with`` block).

    Attributes
    ----------
    A : petsc4py.PETSc.Mat
        −Δ_h (rows scaled to a unit diagonal), distributed by rows along the Morton curve.
    b : petsc4py.PETSc.Vec
        The right-hand side (f and the boundary values moved in).
    P : petsc4py.PETSc.Mat or None
        A separate preconditioning matrix (None: A itself).
    solver : KrylovSolver or None
        The KSP of the last :meth:`solve` (kept, so a later solve reuses its set-up).
    particles : Particles
        This rank's own particles (interior and boundary), in curve order.
    petsc_index : ndarray
        PETSc row of each own particle (−1 at boundary particles).
    own_range : (int, int)
        This rank's rows [start, end) of A.
    h : ndarray
        Smoothing length of each own interior particle, in row order.
    problem, discretisation
        What was assembled, and how.
    times : dict
        Stage → seconds of the assembly (maximum over ranks).
    meta : dict
        Counts, matrix and halo numbers for the summary.
    """

    A: Any
    b: Any
    particles: Particles
    petsc_index: np.ndarray
    own_range: tuple[int, int]
    h: np.ndarray
    problem: Problem
    discretisation: Discretisation
    stages: Any
    meta: dict
    P: Any = None
    solver: Any = None
    t_start: float = 0.0
    scale: np.ndarray | None = None
    preconditioner: Any = None
    #: After :meth:`update_positions`: how the AMG set-up is treated (see there).
    reuse_preconditioner: bool | None = None
    _state: dict = field(default_factory=dict, repr=False)

    @property
    def comm(self):
        return _comm_of(self.particles)

    @property
    def times(self) -> dict:
        return self.stages.reduced()

    @property
    def interior(self) -> np.ndarray:
        """Mask of the own particles that are unknowns (rows of A)."""
        return ~self.particles.boundary

    def solve(self, petsc_options: dict | None = None, ksp=None, rhs=None) -> Solution:
        """Solve A u = b with GMRES + BoomerAMG (or what ``petsc_options`` say).

        Parameters
        ----------
        petsc_options : dict, optional
            PETSc options without the dash (``{"ksp_rtol": 1e-8, "ksp_monitor": None}``),
            applied under the prefix ``sphpetsc_`` and removed afterwards. Passing options
            makes a new KSP; without them a KSP of an earlier solve is reused (its AMG
            set-up too).
        ksp : petsc4py.PETSc.KSP, optional
            Your own configured KSP instead of ours.
        rhs : ndarray, optional
            Another right-hand side for the same A, in this rank's row order (the default is
            :attr:`b`). The returned solution's errors are then against the problem's exact
            solution only if it still applies.

        Returns
        -------
        Solution

        Raises
        ------
        SolverError
            On every rank, if the KSP diverged (the message names the reason and options
            to try).
        """
        from sphpetsc.petsc.solver import KrylovSolver, SolverError

        comm = self.comm
        if ksp is not None or petsc_options is not None or self.solver is None:
            if self.solver is not None:
                self.solver.destroy()
            defaults = dict(getattr(self.discretisation, "solver_options", ()) or ())
            self.solver = KrylovSolver(self.A, self.P, petsc_options, defaults, ksp=ksp)
        b = self.b
        if rhs is not None:
            b = self.b.duplicate()
            b.setArray(np.asarray(rhs, dtype=float))
        x = self.A.createVecRight()
        x.set(0.0)
        st = self._state
        guess = st.pop("guess", None)  # after update_positions: the previous solution
        if self.solver.own:
            self.solver.ksp.setInitialGuessNonzero(guess is not None)
            if guess is not None:
                x.setArray(guess)
        reused = bool(st.get("reusing")) and self.solver.own
        if not reused and self.solver.own:
            self.solver.ksp.getPC().setReusePreconditioner(False)
        before = dict(self.stages.times)
        fallback = None
        ours = ksp is None and petsc_options is None
        cond = self.meta.get("small_system_condition", 0.0)  # only systems ≤ SMALL_SYSTEM
        try:
            if ours and cond > DIRECT_CONDITION:
                # the Krylov answer is only good to cond · rtol (found by the property
                # tests: 59 particles, cond 7.2e5, δ 9.8e-8 for x + y): solve directly
                fallback = f"direct (LU): condition number {cond:.1e}"
                sinfo = self._direct_solve(b, x, SolverError(fallback,
                                                             reason="ILL_CONDITIONED"))
            else:
                try:
                    try:
                        sinfo = self.solver.solve(b, x, self.stages)
                    except SolverError:
                        if not reused:
                            raise
                        # the AMG of earlier positions failed here: set it up afresh
                        reused = False
                        self.solver.ksp.getPC().setReusePreconditioner(False)
                        if guess is None:
                            x.set(0.0)
                        else:
                            x.setArray(guess)
                        sinfo = self.solver.solve(b, x, self.stages)
                except SolverError as exc:
                    if not ours or exc.reason == "SINGULAR_MATRIX":
                        raise
                    sinfo, fallback = self._safety_net(b, x, exc)
            u_int = x.getArray().copy()
        finally:
            x.destroy()
            if b is not self.b:
                b.destroy()
        incr = self.stages.increments(before)  # max over ranks: the same on every rank
        self._judge_reuse(reused, sinfo.iterations, incr)
        st["last_x"] = u_int

        problem, ownp = self.problem, self.particles
        inner = ~ownp.boundary
        u = np.empty(len(ownp))
        f = np.zeros(len(ownp))
        h = np.zeros(len(ownp))
        with collective_errors(comm):  # the user's functions may fail on one rank
            u[inner] = u_int
            u[ownp.boundary] = problem.boundary_values(ownp.points[ownp.boundary])
            exact = problem.exact_values(ownp.points)
            f[inner] = problem.rhs(ownp.points[inner])
            h[inner] = self.h
        delta = l2 = None
        if exact is not None:
            delta = errors.delta(u[inner], exact[inner], comm=comm)
            l2 = errors.l2_error(u[inner], exact[inner], self.particles.domain.area, comm=comm)
        from mpi4py import MPI

        meta = {
            **self.meta,
            "ksp_type": sinfo.ksp_type,
            "pc_type": sinfo.pc_type,
            "relative_residual": (sinfo.residual_norm / sinfo.rhs_norm
                                  if sinfo.rhs_norm else 0.0),
            "wall_time": comm.allreduce(time.perf_counter() - self.t_start, op=MPI.MAX),
        }
        if fallback:
            meta["solver_fallback"] = fallback
        if "updates" in st:
            meta["updates"] = st["updates"]
            meta["preconditioner_reused"] = reused
            meta["initial_guess"] = guess is not None
        return Solution(
            ownp, u, exact, f, h, self.petsc_index, delta=delta, l2_error=l2,
            iterations=sinfo.iterations, converged_reason=sinfo.converged_reason,
            residual_norm=sinfo.residual_norm,
            times={**self.stages.reduced(), **incr},
            peak_rss_mb=comm.allgather(round(peak_rss_mb(), 1)), meta=meta,
        )

    def _judge_reuse(self, reused: bool, iterations: int, times: dict) -> None:
        """Whether a reused AMG set-up paid: its extra iterations (over the solve that set
        it up) cost less than that set-up. A fresh set-up becomes the new yardstick; a
        reuse that did not pay makes the next update set up afresh, and if it was the
        first reuse of its set-up, the next :data:`REUSE_RETRY` updates too."""
        st = self._state
        st["reusing"] = False
        if not reused:
            st["fresh"] = {"iterations": iterations, "setup": times.get("pc setup", 0.0),
                           "per_iteration": times.get("solve", 0.0) / max(iterations, 1)}
            st["reuse_count"] = 0
            return
        st["reuse_count"] = st.get("reuse_count", 0) + 1
        f = st.get("fresh")
        if f is None:
            return
        extra = (iterations - f["iterations"]) * f["per_iteration"]
        if extra > f["setup"]:
            st["rebuild"] = True
            st["skip"] = REUSE_RETRY if st["reuse_count"] == 1 else 0

    def _safety_net(self, b, x, exc) -> tuple[Any, str]:
        """After our Krylov solve failed with ``exc``: a direct solve where it fits, said in
        the summary (``solver_fallback``), else ``exc`` again with the poor rows named.

        A small system (≤ SMALL_SYSTEM unknowns) is solved by PETSc's own LU on every rank
        (the property tests found lsq4 on the L shape's grid of 150 particles with rows of
        negative diagonal, on which GMRES + BoomerAMG breaks down; LU gives δ 2e-13 for
        x + y). A larger one by MUMPS where its estimated memory
        (:func:`~sphpetsc.pipeline.memory.direct_solve_mb`) fits in what this machine has free.
        The net is not the fix: the summary keeps the poor-row count either way.
        """
        from mpi4py import MPI
        from petsc4py import PETSc

        from sphpetsc.petsc.solver import SolverError
        from sphpetsc.pipeline.memory import available_mb, current_rss_mb, direct_solve_mb

        comm = self.comm
        n = self.A.getSize()[0]
        poor = _describe_poor(self.meta, n)
        if n <= SMALL_SYSTEM:
            return self._direct_solve(b, x, exc), f"direct (LU) after {exc.reason}{poor}"
        if not PETSc.Sys.hasExternalPackage("mumps"):
            why = "no direct solver to fall back on (this PETSc has no MUMPS)"
        else:
            nnz_row = self.meta.get("nonzeros", 0) / max(n, 1)
            need = direct_solve_mb(n, nnz_row, comm.Get_size())
            free = available_mb()
            # the same decision on every rank (the solve is collective)
            short = comm.allreduce(free is not None
                                   and need * comm.Get_size() > 0.9 * free, op=MPI.LOR)
            if not short:
                fallback = f"direct (MUMPS LU) after {exc.reason}{poor}"
                return self._direct_solve(b, x, exc, "mumps"), fallback
            why = (f"a direct solve (MUMPS) would need about {need / 1024:.2g} GiB per rank "
                   f"beside the run's {current_rss_mb() / 1024:.2g} GiB, more than is free")
        raise SolverError(f"{exc}{poor}; {why}", reason=exc.reason,
                          iterations=exc.iterations, residuals=exc.residuals,
                          trend=exc.trend, hint=exc.hint) from None

    def _direct_solve(self, b, x, failed, package: str = "petsc") -> Any:
        """Solve by LU: PETSc's own on every rank (PCREDUNDANT, for a small system) or
        MUMPS (distributed); ``failed`` (the Krylov solve's error) is raised if LU fails
        too."""
        from petsc4py import PETSc

        from sphpetsc.petsc.solver import KrylovSolver, SolverError

        if package == "mumps":
            options = {"ksp_type": "preonly", "pc_type": "lu",
                       "pc_factor_mat_solver_type": "mumps"}
        else:
            options = {"ksp_type": "preonly", "pc_type": "redundant",
                       "redundant_pc_type": "lu"}
        direct = KrylovSolver(self.A, self.A, options)
        try:
            x.set(0.0)
            return direct.solve(b, x, self.stages)
        except (PETSc.Error, SolverError):
            raise failed from None
        finally:
            direct.destroy()

    def update_source(self, problem: Problem) -> None:
        """Make :attr:`b` that of ``problem``, whose boundary values g are the same: only the
        source f changes, so A, and the KSP's set-up with it, are reused (collective).

        b is linear in f: row i holds −scale_i·f(x_i) plus boundary terms that depend on g
        alone, so the new b is b + scale·(f_old − f_new) without rebuilding the stencil.

        Raises
        ------
        ValueError
            For a baseline discretisation (its load is not pointwise), or if ``problem``'s g
            differs from the assembled one at this rank's boundary particles.
        """
        ownp = self.particles
        with collective_errors(self.comm):
            if self.scale is None:
                raise ValueError(f"update_source: not available for {self.discretisation.name}"
                                 "; assemble the new problem instead")
            bnd = ownp.points[ownp.boundary]
            if not np.allclose(problem.boundary_values(bnd), self.problem.boundary_values(bnd),
                               rtol=1e-12, atol=1e-14):
                raise ValueError("update_source: the new problem's boundary values g differ "
                                 "from the assembled ones; only f may change (assemble "
                                 "the new problem instead)")
            pts = ownp.points[~ownp.boundary]
            delta_b = self.scale * (self.problem.rhs(pts) - problem.rhs(pts))
        self.b.setArray(self.b.getArray() + delta_b)
        self.problem = problem

    def update_positions(self, points, *, reuse_preconditioner: bool | None = None,
                         initial_guess: bool = True,
                         log: Callable[[str], None] | None = None) -> None:
        """Re-assemble A and b for new positions of the same particles (an ISPH step);
        collective. The next :meth:`solve` reuses this system's KSP.

        Parameters
        ----------
        points : array_like (n_own, d)
            The new positions of this rank's own particles, in the order of
            :attr:`particles` (which is that of every :class:`Solution` of this system:
            ``sol.particles.ids`` says which particle is which), so an ISPH code that
            advects ``sol.particles.points`` with ``sol.u`` passes its result straight
            back. Interior particles must stay strictly inside the domain; boundary
            particles may move along ∂D (their tags and normals are looked up again).
            Ids, count and boundary flags are those of the system.
        reuse_preconditioner : bool, optional
            True: keep the AMG hierarchy of earlier positions (PETSc's
            ``KSPSetReusePreconditioner``); False: set it up for the new matrix. None
            (default, :attr:`reuse_preconditioner`): reuse it while it pays, i.e. while
            a reused solve's extra iterations (over those of the solve that set it up,
            at that solve's time per iteration, maximum over ranks) cost less than the
            set-up did; a first reuse that does not pay is retried only after
            :data:`REUSE_RETRY` updates. A reused one that fails is set up afresh; a
            repartition always sets it up afresh.
        initial_guess : bool
            Start the next solve from the previous solution (``KSPSetInitialGuessNonzero``;
            the tolerance stays relative to ‖b‖, so the answer is as accurate).
        log : callable, optional
            Progress messages.

        Notes
        -----
        The partition is kept while it holds: a particle that moved out of its rank's key
        range along the Morton curve stays on its rank (and in its PETSc row), covered in
        the halo exchange by small boxes around it. When more than :data:`STRAY_LIMIT` of
        some rank's particles are out of their range, the particles are partitioned again
        (rows renumbered, no initial guess). The halo starts from the last radius and is
        grown by the reach check as in :func:`assemble`; the rows are rebuilt (k nearest
        neighbours change as particles move) and so is the PETSc matrix. The compiled
        kernels are not compiled again (the points stay C-contiguous float64).

        Raises
        ------
        ValueError
            On every rank, if some rank passes another number of particles or dimension,
            NaN or infinite positions, interior particles outside D or on ∂D, boundary
            particles off ∂D, or particles that coincide.
        """
        from mpi4py import MPI

        comm = self.comm
        own, disc, stages = self.particles, self.discretisation, self.stages
        bounds = own.domain.bounds
        say = log or (lambda msg: None)
        t0 = time.perf_counter()
        before = dict(stages.times)
        pts, why = None, None
        try:
            pts = _moved_points(own, points)
        except ValueError as exc:
            why = str(exc)
        whys = comm.allgather(why)
        bad = [(r, w) for r, w in enumerate(whys) if w is not None]
        if bad:
            r, w = bad[0]
            where = f" (rank {r})" if comm.Get_size() > 1 else ""
            raise ValueError(f"update_positions{where}: {w}")
        moved = replace(own, points=pts)
        with collective_errors(comm):
            moved = _retag_moved_boundary(own, moved)
        st = self._state
        size = comm.Get_size()
        renumber = False
        cover = None
        with stages("partition"):
            keys = parallel.morton_keys(pts, bounds)
            if size > 1:
                kr = st["key_range"]
                stray = ((keys < kr[0]) | (keys > kr[1])) if kr else np.ones(len(keys), bool)
                frac = comm.allreduce(np.count_nonzero(stray) / max(len(keys), 1), op=MPI.MAX)
                renumber = frac > STRAY_LIMIT
                if renumber:
                    moved, keys = parallel.partition(comm, moved, bounds)
                    pidx, own_range = parallel.number_unknowns(comm, moved)
                else:
                    cover = np.vstack([st["range_boxes"],
                                       _cover_boxes(pts[stray], 2.0 * own.spacing)])
            if not renumber:
                pidx, own_range = self.petsc_index, self.own_range
        say(f"update_positions: {'repartitioned' if renumber else 'partition kept'}")
        local, rows_local, rows_p, radius = _halo_and_rows(
            comm, moved, keys, pidx, own_range, st["radius"], disc, self.preconditioner,
            stages, self.problem, check_duplicates=True, say=say, cover=cover)
        n_int = self.A.getSize()[0]
        mat, b, pmat, meta = _petsc_system(comm, stages, local, rows_local, rows_p,
                                           own_range, n_int, disc, self.preconditioner,
                                           radius)
        old = (self.A, self.b, self.P)
        self.A, self.b, self.P = mat, b, pmat
        self.particles, self.petsc_index, self.own_range = local.own, pidx, own_range
        self.h, self.scale = rows_local.h, rows_local.scale
        self.meta = {**self.meta, **meta}
        st["radius"] = radius
        if renumber:
            self._set_partition(keys, radius)
        # the KSP keeps its type and options; its operators are the new matrices
        reuse = self.reuse_preconditioner if reuse_preconditioner is None \
            else reuse_preconditioner
        if reuse is None:
            if st.pop("rebuild", False):
                reuse = False
            elif st.get("skip", 0) > 0:
                st["skip"] -= 1
                reuse = False
            else:
                reuse = "fresh" in st
        reuse = bool(reuse) and not renumber and self.solver is not None \
            and self.solver.own
        if self.solver is not None:
            self.solver.ksp.setOperators(mat, mat if pmat is None else pmat)
            if self.solver.own:
                self.solver.ksp.getPC().setReusePreconditioner(reuse)
        st["reusing"] = reuse
        if initial_guess and not renumber and "last_x" in st:
            st["guess"] = st["last_x"]
        else:
            st.pop("guess", None)
        for obj in old:
            if obj is not None:
                obj.destroy()
        st["updates"] = st.get("updates", 0) + 1
        st["repartitions"] = st.get("repartitions", 0) + int(renumber)
        self.meta["repartitions"] = st["repartitions"]
        self.meta["update_seconds"] = comm.allreduce(time.perf_counter() - t0, op=MPI.MAX)
        self.meta["update_times"] = stages.increments(
            before, tuple(n for n in stages.times if n not in ("pc setup", "solve")))

    def _set_partition(self, keys: np.ndarray, radius: float) -> None:
        """Remember the partition (this rank's key range and its boxes) and the halo
        radius, for :meth:`update_positions`."""
        st = self._state
        st["radius"] = radius
        d = self.particles.dim
        if self.comm.Get_size() > 1:
            kr = (int(keys.min()), int(keys.max())) if len(keys) else None
            st["key_range"] = kr
            st["range_boxes"] = (parallel.key_range_boxes(*kr, self.particles.domain.bounds, d)
                                 if kr else np.zeros((0, 2 * d)))

    def destroy(self) -> None:
        """Free the PETSc objects (collective)."""
        if self.solver is not None:
            self.solver.destroy()
            self.solver = None
        for name in ("A", "b", "P"):
            obj = getattr(self, name)
            if obj is not None:
                obj.destroy()
                setattr(self, name, None)

    def __enter__(self) -> LinearSystem:
        return self

    def __exit__(self, *exc) -> None:
        self.destroy()


def assemble(particles: Particles, problem: Problem, scheme: Discretisation | None = None, *,
             preconditioner: Discretisation | None = None, stages=None,
             log: Callable[[str], None] | None = None) -> LinearSystem:
    """Partition the particles, build this rank's rows of −Δ_h and the PETSc system;
    collective over the particles' communicator.

    Parameters
    ----------
    particles : Particles
        This rank's share, distributed in any way (from :func:`make_particles`, or a user's
        arrays via :func:`sphpetsc.from_arrays`); it carries the communicator and domain.
    problem : Problem
        f, g (and the exact solution, if known).
    scheme : Scheme or Baseline, optional
        How to discretise: a scheme (:func:`sphpetsc.get_scheme`; default the default
        preset) or a baseline (``get_method("fd5")``, ``get_method("p1fem")``).
    preconditioner : Scheme or Baseline, optional
        Build BoomerAMG from this discretisation's matrix P on the same particles instead of
        from A (``KSP.setOperators(A, P)``): a sparser, closer-to-M-matrix P (``robust``,
        ``p1fem``) makes the AMG set-up cheaper. Its rows are scaled to a unit diagonal.
    stages : sphpetsc.petsc.solver.Stages, optional
        Where to record stage times (PETSc log stages; a new one if omitted).
    log : callable, optional
        Progress messages (the CLI passes a rank-0 printer).

    Returns
    -------
    LinearSystem
    """
    from sphpetsc.petsc.solver import Stages

    _check_arguments(particles, problem, scheme, preconditioner)
    t_start = time.perf_counter()
    comm = _comm_of(particles)
    if particles.domain is None:
        raise ValueError("particles have no domain: make them with make_particles or "
                         "from_arrays (or pass domain= to Particles)")
    disc = get_scheme() if scheme is None else scheme
    domain = particles.domain
    say = log or (lambda msg: None)
    stages = stages or Stages(comm)
    size = comm.Get_size()
    bounds = domain.bounds
    n_global_int = particles.n_interior
    _check_distributed(comm, particles)
    _check_scale(comm, particles.n_interior, particles.n_boundary, disc.name)

    say(f"partition: {particles.n_interior} interior + {particles.n_boundary} boundary "
        f"particles on {size} rank(s) along the Morton curve")
    with stages("partition"):
        own, keys = parallel.partition(comm, particles, bounds)
        pidx, own_range = parallel.number_unknowns(comm, own)

    radius = _initial_radius(disc, particles.spacing)
    local, rows_local, rows_p, radius = _halo_and_rows(
        comm, own, keys, pidx, own_range, radius, disc, preconditioner, stages, problem,
        check_duplicates=particles.layout == "user", say=say)
    mat, b, pmat, meta = _petsc_system(comm, stages, local, rows_local, rows_p, own_range,
                                       n_global_int, disc, preconditioner, radius)
    meta = {
        "interior_particles": int(particles.n_interior),
        "boundary_particles": int(particles.n_boundary),
        "ranks": size,
        "layout": particles.layout,
        "spacing": particles.spacing,
        "solution": problem.name,
        "scheme": disc.name,
        "scheme_parameters": disc.as_dict() if isinstance(disc, Scheme) else {},
        **meta,
    }
    system = LinearSystem(mat, b, local.own, pidx, own_range, rows_local.h, problem, disc,
                          stages, meta, P=pmat, t_start=t_start, scale=rows_local.scale,
                          preconditioner=preconditioner)
    system._set_partition(keys, radius)
    return system


def _halo_and_rows(comm, own: Particles, keys, pidx, own_range, radius: float,
                   disc: Discretisation, preconditioner, stages, problem, *,
                   check_duplicates: bool, say, cover=None):
    """The halo of radius ``radius`` around this rank's particles and their rows (and those
    of ``preconditioner``), the radius grown until every row's reach is inside it
    (collective). Returns (local particles, rows, preconditioner rows or None, radius).

    When the radius grows, only the rows whose reach passed it are built again on the
    larger halo: a row whose reach was inside the radius it was built with is the row a
    holder of all particles builds (LocalRows.reach), so it is kept (its columns mapped to
    the new halo). On 2 ranks the default run needed a second radius, and its stencil was
    built twice."""
    domain = own.domain
    size = comm.Get_size()
    rows_p = None
    prev = None  # (local, rows_local, rows_p, redo) of the attempt before
    for attempt in range(6):
        with stages("halo"):
            local = parallel.exchange_halo(comm, own, keys, pidx, own_range, radius,
                                           domain.bounds, cover=cover)
        lp = local.particles
        if check_duplicates:
            _check_duplicates(comm, lp, local.n_own)
        rows = local.own_rows
        todo = rows if prev is None else rows[prev[3]]
        say(f"stencil: {len(todo)} rows on rank 0, halo radius {radius / own.spacing:.2f}"
            f" dx (attempt {attempt + 1})")
        with collective_errors(comm):
            built = built_p = None
            if prev is None or len(todo):
                built = _local_rows(disc, stages, lp, todo, domain, problem)
                if preconditioner is not None:
                    built_p = _local_rows(preconditioner, stages, lp, todo, domain, problem,
                                          tag="pmat ")
            if prev is None:
                rows_local, rows_p = built, built_p
            else:
                old_local, old_rows, old_p, redo = prev
                rows_local = _merge_rows(old_rows, old_local.particles, built, lp, redo)
                if preconditioner is not None:
                    rows_p = _merge_rows(old_p, old_local.particles, built_p, lp, redo)
        reach = rows_local.reach
        if preconditioner is not None and len(rows):
            reach = np.maximum(reach, rows_p.reach)
        need = float(reach.max()) if len(rows) else 0.0
        grow = comm.allreduce(need > radius, op=_lor())
        if not grow or size == 1:
            break
        prev = (local, rows_local, rows_p, reach > radius)
        radius = max(1.25 * need, 1.1 * radius)
    else:  # pragma: no cover - the reach is bounded by a few spacings
        raise RuntimeError("halo radius did not settle after 6 attempts")
    return local, rows_local, rows_p, radius


def _merge_rows(old: LocalRows, old_lp: Particles, new: LocalRows | None, lp: Particles,
                redo: np.ndarray) -> LocalRows:
    """The rows of ``old`` (built on the halo ``old_lp``), with those where ``redo`` replaced
    by ``new`` (built for them, in order, on the larger halo ``lp``); columns refer to
    ``lp``."""
    # every particle of the smaller halo is in the larger one: find it by id
    order = np.argsort(lp.ids, kind="stable")
    where = order[np.searchsorted(lp.ids, old_lp.ids, sorter=order)]
    merged = replace_rows(old, np.flatnonzero(redo), new, columns=where)
    merged.search_seconds = (getattr(old, "search_seconds", 0.0)
                             + (getattr(new, "search_seconds", 0.0) if new is not None else 0.0))
    return merged


def _petsc_system(comm, stages, local, rows_local: LocalRows, rows_p, own_range,
                  n_global_int: int, disc: Discretisation, preconditioner, radius: float):
    """The checks of the rows, then A, b (and P) in PETSc (collective). Returns
    (A, b, P or None, the matrix and halo numbers of the summary)."""
    from sphpetsc.petsc.solver import build_matrix

    lp = local.particles
    search_t = getattr(rows_local, "search_seconds", 0.0)
    check_singular_rows(rows_local, disc, comm)
    poor = _poor_rows(comm, rows_local, lp)
    with stages("assembly"):
        from petsc4py import PETSc

        # PETSc's index type (int32 here) straight away, and our copies of the rows freed
        # once PETSc holds them: they would otherwise double the peak memory of this stage
        cols = local.petsc_index.astype(PETSc.IntType)[rows_local.indices]
        rows_local.indices = None
        mat = build_matrix(comm, own_range, n_global_int, rows_local.indptr, cols,
                           rows_local.data)
        del cols
        rows_local.data = None
        b = mat.createVecLeft()
        b.setArray(rows_local.rhs)
        pmat = None
        if preconditioner is not None:
            _unit_diagonal(rows_p)
            pcols = local.petsc_index.astype(PETSc.IntType)[rows_p.indices]
            pmat = build_matrix(comm, own_range, n_global_int, rows_p.indptr, pcols,
                                rows_p.data)
            del pcols
    small_cond = None
    if n_global_int <= SMALL_SYSTEM:  # a few particles: rows may depend on each other
        small_cond = _check_small(comm, mat, disc)
    minfo = mat.getInfo()  # collective: every rank calls it
    # the interpolator's search, timed inside the stencil stage (collective on every rank:
    # a rank without rows has no search time but must reduce all the same)
    st = comm.allreduce(search_t, op=_max())
    if st:
        stages.times["neighbour search"] = stages.times.get("neighbour search", 0.0) + st
        stages.times["stencil"] = max(0.0, stages.times.get("stencil", 0.0) - st)
    meta = {
        "nonzeros": int(minfo["nz_used"]),
        "mallocs": int(minfo["mallocs"]),
        "halo_radius_spacings": radius / lp.spacing,
        "halo_particles": comm.allreduce(len(lp) - local.n_own),
        # per rank too: the sum hides the largest halo, which bounds a rank's work
        "halo_particles_per_rank": comm.allgather(len(lp) - local.n_own),
        **poor,
    }
    if small_cond is not None:
        meta["small_system_condition"] = small_cond
    if pmat is not None:
        meta["pmat"] = preconditioner.name
        meta["pmat_nonzeros"] = int(pmat.getInfo()["nz_used"])
    return mat, b, pmat, meta


def solve(particles: Particles, problem: Problem, scheme: Discretisation | None = None, *,
          petsc_options: dict | None = None, preconditioner: Discretisation | None = None,
          stages=None, log: Callable[[str], None] | None = None) -> Solution:
    """Assemble and solve in one call (collective); the system is freed afterwards.

    Parameters
    ----------
    particles, problem, scheme, preconditioner, stages, log
        As for :func:`assemble`.
    petsc_options : dict, optional
        As for :meth:`LinearSystem.solve`.

    Returns
    -------
    Solution
    """
    _check_arguments(particles, problem, scheme, preconditioner)
    with assemble(particles, problem, scheme, preconditioner=preconditioner, stages=stages,
                  log=log) as system:
        return system.solve(petsc_options=petsc_options)


def _check_arguments(particles, problem, scheme, preconditioner) -> None:
    """One ValueError naming the argument for a wrong type (a name string, say), instead of
    an AttributeError from deep inside."""
    if not isinstance(particles, Particles):
        raise ValueError("particles must be Particles (from make_particles or from_arrays), "
                         f"got {type(particles).__name__} {particles!r:.60}")
    if not isinstance(problem, Problem):
        raise ValueError("problem must be a Problem (e.g. get_problem('u1')), got "
                         f"{type(problem).__name__} {problem!r:.60}")
    for what, disc in (("scheme", scheme), ("preconditioner", preconditioner)):
        if disc is not None and not (isinstance(disc, Scheme)
                                     or callable(getattr(disc, "local_rows", None))):
            raise ValueError(f"{what} must be a Discretisation from get_method(...) or None, "
                             f"got {type(disc).__name__} {disc!r:.60}")


def _local_rows(disc: Discretisation, stages, lp: Particles, rows, domain, problem,
                tag: str = "") -> LocalRows:
    """This rank's rows: a baseline's, or the scheme's stencil (search timed apart); stage
    names start with ``tag``."""
    if not isinstance(disc, Scheme):
        with stages(f"{tag}stencil"):
            return disc.local_rows(lp.points, lp.boundary, lp.ids, rows, problem, lp.spacing)
    with stages(f"{tag}neighbour search"):
        itp = scheme_interpolator(disc, lp.points, lp.ids, lp.spacing, bounds=domain.bounds)
    with stages(f"{tag}stencil"):
        out = assemble_rows(lp.points, lp.boundary, lp.ids, rows, domain, problem, disc,
                            lp.spacing, interpolator=itp)
    out.search_seconds = itp.search_seconds
    return out


#: :meth:`LinearSystem.update_positions` partitions again when more than this fraction of
#: some rank's particles have left its key range along the curve.
STRAY_LIMIT = 0.05
#: After a first reuse of an AMG set-up that did not pay, this many updates set it up
#: afresh before a reuse is tried again (the motion may slow down).
REUSE_RETRY = 5


def _moved_points(own: Particles, points) -> np.ndarray:
    """``points`` as new positions of ``own`` (C-contiguous float64, as the compiled
    kernels were compiled for), or a ValueError saying what is wrong with them."""
    try:
        pts = np.ascontiguousarray(points, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"points must be an array of shape {own.points.shape}, got "
                         f"{type(points).__name__}") from None
    if pts.shape != own.points.shape:
        raise ValueError(
            f"this rank holds {len(own)} particles in {own.dim}D but got points of shape "
            f"{pts.shape}; pass the new positions of system.particles in its order (the "
            "same particles: count, ids and boundary flags are the system's)")
    finite = np.isfinite(pts).all(axis=1)
    if not finite.all():
        i = int(np.flatnonzero(~finite)[0])
        raise ValueError(f"{np.count_nonzero(~finite)} position(s) are NaN or infinite, "
                         f"e.g. particle id {int(own.ids[i])}")
    domain, tol = own.domain, 1e-9 * own.spacing
    inner = ~own.boundary
    dist = domain.distance(pts[inner]) if inner.any() else np.zeros(0)
    out = np.flatnonzero(~(dist > tol))
    if len(out):
        i = int(np.flatnonzero(inner)[out[0]])
        where = "outside the domain" if dist[out[0]] < -tol else "on ∂D"
        raise ValueError(
            f"{len(out)} interior particle(s) moved {where}, e.g. id {int(own.ids[i])} to "
            f"({', '.join(f'{c:.6g}' for c in pts[i])}); interior particles must stay "
            f"strictly inside {domain!r}")
    moved_b = own.boundary & np.any(pts != own.points, axis=1)
    if moved_b.any():
        off = np.flatnonzero(moved_b)[np.abs(domain.distance(pts[moved_b])) > tol]
        if len(off):
            i = int(off[0])
            raise ValueError(f"{len(off)} boundary particle(s) moved off ∂D, e.g. id "
                             f"{int(own.ids[i])} to "
                             f"({', '.join(f'{c:.6g}' for c in pts[i])})")
    return pts


def _retag_moved_boundary(own: Particles, moved: Particles) -> Particles:
    """``moved`` with the tags and normals of boundary particles that moved looked up again
    in the domain (those that stayed keep theirs, given or not)."""
    if moved.tags is None:
        return moved
    m = own.boundary & np.any(moved.points != own.points, axis=1)
    if not m.any():
        return moved
    sub = replace(moved.take(m), tags=None, corner_tags=None, normals=None).with_tags()
    tags, corner, normals = moved.tags.copy(), moved.corner_tags.copy(), moved.normals.copy()
    tags[m], corner[m], normals[m] = sub.tags, sub.corner_tags, sub.normals
    return replace(moved, tags=tags, corner_tags=corner, normals=normals)


def _cover_boxes(points: np.ndarray, cell: float) -> np.ndarray:
    """A few boxes (k, 2d) whose union holds ``points``: the bounding box of the points in
    each grid cell of side ``cell``."""
    d = points.shape[1] if points.ndim == 2 else 2
    if len(points) == 0:
        return np.zeros((0, 2 * d))
    _, inv = np.unique(np.floor(points / cell).astype(np.int64), axis=0,
                       return_inverse=True)
    inv = inv.ravel()
    order = np.argsort(inv, kind="stable")
    starts = np.flatnonzero(np.r_[True, np.diff(inv[order]) != 0])
    p = points[order]
    return np.hstack([np.minimum.reduceat(p, starts, axis=0),
                      np.maximum.reduceat(p, starts, axis=0)])


#: How many of the worst rows the summary (and a failed solve's message) names.
WORST_ROWS = 3


def _poor_rows(comm, rows: LocalRows, lp: Particles) -> dict:
    """How many rows are poor (:data:`~sphpetsc.discretisation.stencil.POOR_ROW_RATIO`) over all
    ranks,
    and the worst few: where they are, their diagonal and off-diagonal ratio (collective).
    """
    diag, ratio = rows.quality if rows.quality is not None else row_quality(rows)
    bad = np.flatnonzero(~(ratio <= POOR_ROW_RATIO))
    worst = bad[np.argsort(-ratio[bad], kind="stable")[:WORST_ROWS]]
    mine = [(float(ratio[i]), [float(v) for v in lp.points[rows.rows[i]]], float(diag[i]))
            for i in worst]
    count = comm.allreduce(len(bad))
    every = [w for part in comm.allgather(mine) for w in part]
    every.sort(key=lambda w: (-w[0], w[1]))
    return {"poor_rows": int(count),
            "worst_rows": [{"point": p, "diagonal": d, "ratio": r}
                           for r, p, d in every[:WORST_ROWS]]}


def _describe_poor(meta: dict, n_rows: int) -> str:
    """The poor rows of a system in a few words (for a failed solve's message)."""
    count = meta.get("poor_rows")
    if count is None:
        return ""
    if not count:
        return f"; no poor rows (every diagonal positive, Σ|a_im|/a_ii ≤ {POOR_ROW_RATIO:g})"
    where = ", ".join(
        "(" + ", ".join(f"{c:.4g}" for c in w["point"]) + ") "
        + (f"diagonal {w['diagonal']:.3g}" if not w["diagonal"] > 0
           else f"Σ|a_im|/a_ii {w['ratio']:.3g}")
        for w in meta.get("worst_rows", []))
    return (f"; {count:,} of {n_rows:,} rows are poor (diagonal ≤ 0 or Σ|a_im|/a_ii > "
            f"{POOR_ROW_RATIO:g}), the worst at {where}")


def _check_small(comm, mat, disc) -> float:
    """The dense rank check of a small system (collective): rank 0 gathers the rows;
    returns the condition number (on every rank)."""
    ai, aj, av = mat.getValuesCSR()
    lo, hi = mat.getOwnershipRange()
    n = mat.getSize()[0]
    parts = comm.gather((lo, hi, ai, aj, av), root=0)
    with collective_errors(comm):
        if comm.Get_rank() == 0:
            dense = np.zeros((n, n))
            for lo_, hi_, ai_, aj_, av_ in parts:
                r = np.repeat(np.arange(lo_, hi_), np.diff(ai_))
                dense[r, aj_] = av_
            cond = check_small_system(dense, disc)
    return float(comm.bcast(cond if comm.Get_rank() == 0 else None, root=0))


def _unit_diagonal(rows: LocalRows) -> None:
    """Scale each row (in place) so that its diagonal entry is 1: a preconditioning matrix
    of another discretisation then matches A's unit-diagonal rows."""
    counts = np.diff(rows.indptr)
    row_of = np.repeat(np.arange(len(rows.rows)), counts)
    on_diag = rows.indices == rows.rows[row_of]
    diag = np.ones(len(rows.rows))
    diag[row_of[on_diag]] = rows.data[on_diag]
    rows.data = rows.data / np.repeat(np.abs(diag), counts)


def _lor():
    from mpi4py import MPI

    return MPI.LOR


def _max():
    from mpi4py import MPI

    return MPI.MAX


def _check_scale(comm, n_interior: int, n_boundary: int | None, name: str) -> None:
    """Refuse, before allocating, a run that cannot fit in this machine's memory or whose
    numbers PETSc's integers cannot hold (collective: every rank raises alike)."""
    from mpi4py import MPI
    from petsc4py import PETSc

    from sphpetsc.pipeline import memory

    node = comm.Split_type(MPI.COMM_TYPE_SHARED)
    here = node.Get_size()
    node.Free()
    # a custom scheme's stencil size is unknown: the default preset's is a fair guess
    nnz = memory.NNZ_PER_ROW.get(name, memory.NNZ_PER_ROW["lsq"])
    with collective_errors(comm):
        nb = 4 * int(np.sqrt(n_interior)) if n_boundary is None else n_boundary
        memory.check_index_range(n_interior + nb, index_dtype=PETSc.IntType)
        est = memory.estimate_peak_mb(n_interior, comm.Get_size(), nnz_per_row=nnz,
                                      n_boundary=nb)
        memory.check_fits(est, comm.Get_size(), ranks_here=here)


def _check_distributed(comm, particles: Particles) -> None:
    """Counts agree with the metadata (catches a user's inconsistent shares early)."""
    nint = comm.allreduce(int(np.count_nonzero(~particles.boundary)))
    nb = comm.allreduce(int(np.count_nonzero(particles.boundary)))
    if nint != particles.n_interior or nb != particles.n_boundary:
        raise ValueError(
            f"particles: ranks hold {nint} interior and {nb} boundary particles, but the "
            f"metadata says {particles.n_interior} and {particles.n_boundary}; pass "
            "totals= and id_offset= to from_arrays when each rank holds a share"
        )
    if nint < 1:
        raise ValueError("particles: no interior particles (unknowns)")


def _check_duplicates(comm, lp: Particles, n_own: int) -> None:
    pairs = find_duplicates(lp.points, 1e-9 * lp.spacing)
    bad = pairs[(pairs < n_own).any(axis=1)] if len(pairs) else pairs
    nbad = comm.allreduce(len(bad))
    if nbad:
        raise ValueError(
            f"{nbad} pair(s) of duplicate particles (closer than 1e-9 of the spacing) across "
            "ranks' shares; remove the duplicates"
        )


def write(solution: Solution, path) -> str:
    """Write the solution as ``.vtu`` (one rank) or ``.vtu`` pieces + ``.pvtu`` (several);
    collective, all-or-nothing. Returns the path of the main file."""
    from sphpetsc.io.output import write_solution

    return str(write_solution(path, solution.particles.points, solution.point_data(),
                              comm=solution.comm))
