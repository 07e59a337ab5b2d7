"""The :class:`LinearSystem` A u = b of one problem on distributed particles: solved (several
times if you like), its source or its particles' positions updated, its PETSc objects
freed. Made by :func:`sphpetsc.api.assemble`."""

from __future__ import annotations

import time
import warnings
from dataclasses import replace
from typing import Any, Callable

import numpy as np

from sphpetsc.collective import collective_errors
from sphpetsc.exceptions import SolverError
from sphpetsc.parallel import partition as parallel
from sphpetsc.particles.container import Particles
from sphpetsc.pipeline import moving
from sphpetsc.pipeline.checks import comm_of
from sphpetsc.pipeline.direct import DIRECT_CONDITION, direct_solve, safety_net
from sphpetsc.pipeline.memory import peak_rss_mb, release_free_memory
from sphpetsc.pipeline.moving import cover_boxes, moved_points, retag_moved_boundary
from sphpetsc.pipeline.rows import Discretisation, halo_and_rows, petsc_system
from sphpetsc.pipeline.solution import Solution
from sphpetsc.pipeline.values import local_values
from sphpetsc.problems import errors
from sphpetsc.problems.problem import Problem

__all__ = ["MISMATCH_WARNING", "LinearSystem"]

#: An all-Neumann mismatch ψ·b / Σ|ψ_i b_i| above this is far above the discretisation
#: error (exact data give 1e-9 with lsq4p, 1e-6 with lsq at 5,000 particles): a warning.
MISMATCH_WARNING = 1e-3


class LinearSystem:
    """The assembled system A u = b of one problem on distributed particles.

    Made by :func:`~sphpetsc.api.assemble`; the DOLFINx ``LinearProblem`` of this package.
    Solve it with :meth:`solve` (several times, with other options or right-hand sides, if
    you like), and free its PETSc objects with :meth:`destroy` (or use it in a ``with``
    block).

    Attributes
    ----------
    A : petsc4py.PETSc.Mat
        −Δ_h (rows scaled to a unit diagonal), distributed by rows along the Morton curve:
        PETSc's AIJ, or, after a default solve of a large system, the same matrix as
        hypre's own (:func:`~sphpetsc.petsc.solver.hypre_operator`; ``A.convert("aij")``
        for an AIJ copy).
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
    problem, discretisation
        What was assembled, and how.
    reuse_preconditioner : bool or None
        After :meth:`update_positions`: how the AMG set-up is treated (see there).
    """

    def __init__(self, A: Any, b: Any, particles: Particles, petsc_index: np.ndarray,
                 own_range: tuple[int, int], problem: Problem,
                 discretisation: Discretisation, *, P: Any = None, h: np.ndarray,
                 stages: Any, meta: dict, t_start: float = 0.0,
                 scale: np.ndarray | None = None, preconditioner: Any = None,
                 keys: np.ndarray | None = None, radius: float = 0.0, local: Any = None,
                 conditions: Any = None) -> None:
        self.A, self.b, self.P = A, b, P
        self._local = local  # own and halo particles (the halo update of the solution)
        self._cond = conditions  # FluxData and the flux rows (pipeline.flux)
        self._psi = None  # the transposed null vector of an all-Neumann A
        self.solver: Any = None
        self.particles = particles
        self.petsc_index = petsc_index
        self.own_range = own_range
        self.problem = problem
        self.discretisation = discretisation
        self.reuse_preconditioner: bool | None = None
        self._h = h  # smoothing length of each own interior particle, in row order
        self._stages = stages
        self._meta = meta
        self._t_start = t_start
        self._scale = scale  # b's factor of f (None: a baseline's load is not pointwise)
        self._preconditioner = preconditioner
        self._state: dict = {}  # the partition, halo radius and AMG reuse between updates
        if keys is not None:
            self._set_partition(keys, radius)

    def __repr__(self) -> str:
        n = self.A.getSize()[0] if self.A is not None else 0
        return (f"LinearSystem({n} unknowns, {getattr(self.discretisation, 'name', '?')}, "
                f"rows {self.own_range} on this rank)")

    @property
    def comm(self):
        """The particles' communicator."""
        return comm_of(self.particles)

    @property
    def times(self) -> dict:
        """Stage → seconds of the assembly so far (maximum over ranks; collective)."""
        return self._stages.reduced()

    @property
    def row_scale(self) -> np.ndarray | None:
        """Each own row's factor of f in :attr:`b` (b_i = −s_i f(x_i) plus terms of the
        boundary data), in row order; the diagonal of c u is s_i c(x_i) too. None for a
        baseline (its load is not pointwise). A copy.

        With it a time step makes its own right-hand side for :meth:`solve` (``rhs=``):
        examples/heat.py."""
        return None if self._scale is None else np.array(self._scale, dtype=float)

    @property
    def interior_mask(self) -> np.ndarray:
        """Mask of the own particles that are unknowns (rows of A)."""
        return ~self.particles.boundary

    @property
    def interior(self) -> np.ndarray:
        """Deprecated: :attr:`interior_mask` (``Particles.interior`` holds points)."""
        warnings.warn("LinearSystem.interior is now interior_mask", DeprecationWarning,
                      stacklevel=2)
        return self.interior_mask

    @property
    def meta(self) -> dict:
        """Deprecated: :meth:`to_dict`."""
        warnings.warn("LinearSystem.meta is now to_dict()", DeprecationWarning, stacklevel=2)
        return self.to_dict()

    def to_dict(self) -> dict:
        """The assembly's numbers: counts, scheme, matrix (``nonzeros``, ``mallocs``), halo
        (``halo_radius_spacings``, ``halo_particles``, ``halo_particles_per_rank``), row
        quality (``poor_rows``, ``worst_rows``) and, after :meth:`update_positions`, the
        updates'. A copy: the same on every rank except the per-rank lists' order."""
        return dict(self._meta)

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
        from sphpetsc.petsc.solver import (
            HYPRE_MATRIX_FROM,
            SINGULAR_OPTIONS,
            KrylovSolver,
            attach_null_spaces,
            hypre_operator,
        )

        comm = self.comm
        singular = bool(self._meta.get("null_space"))
        defaults = dict(getattr(self.discretisation, "solver_options", ()) or ())
        if singular:
            defaults.update(SINGULAR_OPTIONS)
            if self._psi is None:
                with self._stages("null space"):
                    self._psi, its = attach_null_spaces(self.A, defaults)
                self._meta["null_space_iterations"] = its
        if ksp is not None or petsc_options is not None or self.solver is None:
            if self.solver is not None:
                self.solver.destroy()
            self.solver = KrylovSolver(self.A, self.P, petsc_options, defaults, ksp=ksp)
            if self.A.getType() == "hypre" and self.solver.ksp.getPC().getType() != "hypre":
                # an earlier default solve gave A to hypre (hypre_operator): MUMPS, ILU
                # and the rest take only PETSc's AIJ, and PETSc 3.18 crashed (SEGV) when
                # this matrix was converted back for them
                self.solver.destroy()
                self.solver = None
                raise SolverError(
                    "this system's A was handed to hypre by its first (default) solve "
                    f"(>= {HYPRE_MATRIX_FROM:,} unknowns, to save a copy of A): assemble it "
                    "again for another preconditioner, or give those options to the first "
                    "solve", reason="OPERATOR_IS_HYPRE")
        if self.solver.own and not singular:
            # BoomerAMG on A: hypre's own matrix, not a copy of it beside PETSc's AIJ
            # (the largest saving of the solve's memory; the conversion is what PCSetUp
            # would do anyway)
            with self._stages("pc setup"):
                hypre_operator(self.solver.ksp, self.A)
        b = self.b
        if rhs is not None or singular:
            b = self.b.duplicate()
            b.setArray(self.b.getArray() if rhs is None else np.asarray(rhs, dtype=float))
        if singular:  # the discrete ∫f − ∮g_N: b's part along ψ
            psi = self._psi
            pb = psi.dot(b)
            tmp = psi.duplicate()
            tmp.pointwiseMult(psi, b)
            tmp.abs()
            total = tmp.sum()
            tmp.destroy()
            self._meta["mismatch"] = float(pb / total) if total else 0.0
            b.axpy(-pb, psi)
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
        before = dict(self._stages.times)
        fallback = None
        ours = ksp is None and petsc_options is None
        cond = self._meta.get("small_system_condition", 0.0)  # only systems ≤ SMALL_SYSTEM
        try:
            if ours and cond > DIRECT_CONDITION:
                # the Krylov answer is only good to cond · rtol (found by the property
                # tests: 59 particles, cond 7.2e5, δ 9.8e-8 for x + y): solve directly
                fallback = f"direct (LU): condition number {cond:.1e}"
                sinfo = direct_solve(self.A, self._stages, b, x,
                                     SolverError(fallback, reason="ILL_CONDITIONED"))
            else:
                try:
                    try:
                        sinfo = self.solver.solve(b, x, self._stages)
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
                        sinfo = self.solver.solve(b, x, self._stages)
                except SolverError as exc:
                    if not ours or exc.reason == "SINGULAR_MATRIX":
                        raise
                    sinfo, fallback = safety_net(comm, self.A, self._stages, self._meta,
                                                  b, x, exc)
            u_int = x.getArray().copy()
            vals = None
            if self._local is not None:  # the halo update: every rank takes part
                with collective_errors(comm):
                    vals = local_values(self._local, x, self._cond,
                                        self.problem.boundary_values, self.discretisation)
        finally:
            x.destroy()
            if b is not self.b:
                b.destroy()
        incr = self._stages.increments(before)  # max over ranks: the same on every rank
        self._judge_reuse(reused, sinfo.iterations, incr)
        st["last_x"] = u_int

        problem, ownp = self.problem, self.particles
        inner = ~ownp.boundary
        u = np.empty(len(ownp))
        f = np.zeros(len(ownp))
        h = np.zeros(len(ownp))
        from mpi4py import MPI

        with collective_errors(comm):  # the user's functions may fail on one rank
            exact = problem.exact_values(ownp.points)
            unknown = inner if vals is None else vals.unknown
            if vals is not None and singular:  # stated normalisation: the exact mean
                n_unk = comm.allreduce(int(np.count_nonzero(unknown)), op=MPI.SUM)
                mean = comm.allreduce(float(vals.own[unknown].sum()), op=MPI.SUM) / n_unk
                target = 0.0 if exact is None else comm.allreduce(
                    float(exact[unknown].sum()), op=MPI.SUM) / n_unk
                vals.shift(target - mean)
            if vals is not None:
                u[:] = vals.own
            else:
                u[inner] = u_int
                u[ownp.boundary] = problem.boundary_values(ownp.points[ownp.boundary])
            f[inner] = problem.rhs(ownp.points[inner])
            h[inner] = self._h
        delta = l2 = None
        if exact is not None:
            delta = errors.delta(u[unknown], exact[unknown], comm=comm)
            l2 = errors.l2_error(u[unknown], exact[unknown], self.particles.domain.area,
                                 comm=comm)

        meta = {
            **self._meta,
            "ksp_type": sinfo.ksp_type,
            "pc_type": sinfo.pc_type,
            "relative_residual": (sinfo.residual_norm / sinfo.rhs_norm
                                  if sinfo.rhs_norm else 0.0),
            "wall_time": comm.allreduce(time.perf_counter() - self._t_start, op=MPI.MAX),
        }
        if fallback:
            meta["solver_fallback"] = fallback
        if singular:
            mismatch = self._meta.get("mismatch", 0.0)
            if abs(mismatch) > MISMATCH_WARNING and comm.Get_rank() == 0:
                warnings.warn(f"all-Neumann data: the discrete ∫f − ∮g_N mismatch is "
                              f"{mismatch:.2e} of Σ|ψ_i b_i| (far above the discretisation "
                              "error): the data are not compatible; its part along ψ was "
                              "removed", stacklevel=2)
        if "updates" in st:
            meta["updates"] = st["updates"]
            meta["preconditioner_reused"] = reused
            meta["initial_guess"] = guess is not None
        return Solution(
            ownp, u, exact, f, h, self.petsc_index, delta=delta, l2_error=l2,
            iterations=sinfo.iterations, converged_reason=sinfo.converged_reason,
            residual_norm=sinfo.residual_norm,
            times={**self._stages.reduced(), **incr},
            peak_rss_mb=comm.allgather(round(peak_rss_mb(), 1)), meta=meta,
            values=vals, exact_gradient=problem.exact_gradient,
        )

    def _judge_reuse(self, reused: bool, iterations: int, times: dict) -> None:
        """Whether the next update reuses the AMG set-up
        (:func:`~sphpetsc.pipeline.moving.judge_reuse`): a fresh set-up becomes the new
        yardstick, recording how its solve started (``start``: zero, the previous or the
        carried solution), so a reuse is only judged against a set-up that started
        alike."""
        st = self._state
        st["reusing"] = False
        if not reused:
            st["fresh"] = moving.setup_record(times.get("pc setup", 0.0), iterations,
                                              times.get("solve", 0.0),
                                              st.pop("start", "zero"))
            st["reuse_count"] = 0
            return
        st.pop("start", None)
        st["reuse_count"] = st.get("reuse_count", 0) + 1
        f = st.get("fresh")
        if f is None:
            return
        rebuild, skip = moving.judge_reuse(f, iterations)
        if rebuild:
            st["rebuild"] = True
            st["skip"] = skip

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
            if self._scale is None:
                raise ValueError(f"update_source: not available for {self.discretisation.name}"
                                 "; assemble the new problem instead")
            bnd = ownp.points[ownp.boundary]
            if not np.allclose(problem.boundary_values(bnd), self.problem.boundary_values(bnd),
                               rtol=1e-12, atol=1e-14):
                raise ValueError("update_source: the new problem's boundary values g differ "
                                 "from the assembled ones; only f may change (assemble "
                                 "the new problem instead)")
            pts = ownp.points[~ownp.boundary]
            delta_b = self._scale * (self.problem.rhs(pts) - problem.rhs(pts))
        self.b.setArray(self.b.getArray() + delta_b)
        self.problem = problem

    def update_positions(self, points, *, reuse_preconditioner: bool | None = None,
                         initial_guess: bool | str = True,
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
            (default, :attr:`reuse_preconditioner`): reuse it while it pays, i.e. until
            the next reuse, predicted from the last one's iterations and their growth
            (at the time per iteration of the solve that set it up, maximum over
            ranks), would cost more than the mean cost per solve of that set-up so far
            (set-up included); a first reuse that cost more than a solve with a new
            set-up is retried only after :data:`~sphpetsc.pipeline.moving.REUSE_RETRY`
            updates. The solve that set it
            up must have started as the next one will (zero, previous or carried guess):
            the first update after :func:`~sphpetsc.api.assemble` (whose solve started
            from zero) sets it up afresh. A reused one that fails is set up afresh; a
            repartition always sets it up afresh.
        initial_guess : bool or {'carried', 'previous'}
            Start the next solve from the previous solution (``KSPSetInitialGuessNonzero``;
            the tolerance stays relative to ‖b‖, so the answer is as accurate). True or
            ``'carried'``: that solution carried to the new positions by a local quartic
            fit in 2D (:func:`~sphpetsc.pipeline.moving.carried_guess`;
            docs/results/moving/: 7-8 instead of 21 iterations at 0.1·dx a step, 13-14 with
            a quadratic); ``'previous'``: its values as
            they were; False: zero.
        log : callable, optional
            Progress messages.

        Notes
        -----
        The partition is kept while it holds: a particle that moved out of its rank's key
        range along the Morton curve stays on its rank (and in its PETSc row), covered in
        the halo exchange by small boxes around it. When more than
        :data:`~sphpetsc.pipeline.moving.STRAY_LIMIT` of some rank's particles are out
        of their range, the particles are partitioned again (rows renumbered, no initial
        guess). The halo starts from the last radius and is grown by the reach check as
        in :func:`~sphpetsc.api.assemble`; the rows are rebuilt (k nearest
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
        own, disc, stages = self.particles, self.discretisation, self._stages
        bounds = own.domain.bounds
        say = log or (lambda msg: None)
        t0 = time.perf_counter()
        before = dict(stages.times)
        pts, why = None, None
        try:
            pts = moved_points(own, points)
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
            moved = retag_moved_boundary(own, moved)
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
                renumber = frac > moving.STRAY_LIMIT
                if renumber:
                    moved, keys = parallel.partition(comm, moved, bounds)
                    pidx, own_range = parallel.number_unknowns(comm, moved)
                else:
                    cover = np.vstack([st["range_boxes"],
                                       cover_boxes(pts[stray], 2.0 * own.spacing)])
            if not renumber:
                pidx, own_range = self.petsc_index, self.own_range
        say(f"update_positions: {'repartitioned' if renumber else 'partition kept'}")
        local, rows_local, rows_p, radius, cond = halo_and_rows(
            comm, moved, keys, pidx, own_range, st["radius"], disc, self._preconditioner,
            stages, self.problem, check_dups=True, say=say, cover=cover)
        n_int = self.A.getSize()[0]
        mat, b, pmat, meta = petsc_system(comm, stages, local, rows_local, rows_p,
                                           own_range, n_int, disc, self._preconditioner,
                                           radius,
                                           singular=bool(self._meta.get("null_space")))
        old = (self.A, self.b, self.P)
        self.A, self.b, self.P = mat, b, pmat
        self.particles, self.petsc_index, self.own_range = local.own, pidx, own_range
        self._local, self._cond = local, cond
        if self._psi is not None:  # the new A has its own transposed null space
            self._psi.destroy()
            self._psi = None
        self._h, self._scale = rows_local.h, rows_local.scale
        self._meta = {**self._meta, **meta}
        st["radius"] = radius
        if renumber:
            self._set_partition(keys, radius)
        guessing = bool(initial_guess) and not renumber and "last_x" in st
        start = ("previous" if initial_guess == "previous" else "carried") if guessing \
            else "zero"
        st["start"] = start
        # the KSP keeps its type and options; its operators are the new matrices
        reuse = self.reuse_preconditioner if reuse_preconditioner is None \
            else reuse_preconditioner
        if reuse is None:
            if st.pop("rebuild", False):
                reuse = False
            elif st.get("skip", 0) > 0:
                st["skip"] -= 1
                reuse = False
            else:  # a yardstick that started as this solve will (guess or not)
                reuse = st.get("fresh", {}).get("start") == start
        reuse = bool(reuse) and not renumber and self.solver is not None \
            and self.solver.own
        if self.solver is not None:
            self.solver.ksp.setOperators(mat, mat if pmat is None else pmat)
            if self.solver.own:
                self.solver.ksp.getPC().setReusePreconditioner(reuse)
        st["reusing"] = reuse
        if renumber:  # rows renumbered: the guess's kept neighbour lists are void
            st.pop("guess_lists", None)
        if guessing:
            inner = ~own.boundary
            lists = st.setdefault("guess_lists", moving.GuessLists())
            with stages("initial guess"):
                st["guess"] = moving.initial_guess(
                    initial_guess, own.points[inner], pts[inner],
                    self.petsc_index[inner] - self.own_range[0], st["last_x"],
                    lists=lists, spacing=own.spacing)
            self._meta["guess_list_searches"] = lists.built
        else:
            st.pop("guess", None)
        for obj in old:
            if obj is not None:
                obj.destroy()
        st["updates"] = st.get("updates", 0) + 1
        st["repartitions"] = st.get("repartitions", 0) + int(renumber)
        self._meta["repartitions"] = st["repartitions"]
        self._meta["update_seconds"] = comm.allreduce(time.perf_counter() - t0, op=MPI.MAX)
        self._meta["update_times"] = stages.increments(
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
        if self._psi is not None:
            self._psi.destroy()
            self._psi = None
        for name in ("A", "b", "P"):
            obj = getattr(self, name)
            if obj is not None:
                obj.destroy()
                setattr(self, name, None)
        # hypre's and the solve's smaller blocks stay resident in the heap once freed: a
        # 5·10^5 solve left 327 MB per rank (start 208), 229 after this; the next run's
        # start (the bench's 4·10^6 after its 10^6: 501 MB per rank) is what it leaves
        release_free_memory()

    def __enter__(self) -> LinearSystem:
        return self

    def __exit__(self, *exc) -> None:
        self.destroy()
