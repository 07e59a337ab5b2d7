"""The library in a few calls: particles, solve, write, summary.

    from mpi4py import MPI
    import sphpetsc

    comm = MPI.COMM_WORLD
    domain = sphpetsc.UnitSquare()
    parts = sphpetsc.make_particles(comm, domain, 100_000, layout="halton", seed=0)
    sol = sphpetsc.solve(comm, domain, sphpetsc.get_problem("u3"), sphpetsc.get_scheme("lsq"),
                         parts)
    path = sphpetsc.write(sol, "out/solution.pvtu")
    print(sol.summary())            # the same numbers on every rank

Data flow: generate (each rank its block of ids) → partition along the Morton curve →
halo → rows of −Δ_h (:func:`sphpetsc.stencil.assemble_rows`) → PETSc MPIAIJ → KSP →
output. The halo radius is checked after the rows are built (every row reports the reach
it depended on) and grown if any row needed more, so the answer never depends on the
number of ranks.
"""

from __future__ import annotations

import resource
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from . import parallel
from .domain import Domain
from .interpolation import make_interpolator
from .particles import Particles, find_duplicates, generate
from .problems import Problem
from .quadrature import circle_rule
from .schemes import Scheme
from .stencil import LocalRows, assemble_rows

__all__ = ["Solution", "make_particles", "solve", "write"]


def _rss_mb() -> float:
    # ru_maxrss is in KiB on Linux
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def make_particles(comm, domain: Domain, n: int, layout: str = "halton", seed: int = 0
                   ) -> Particles:
    """This rank's block of the particles of :func:`sphpetsc.particles.generate`.

    Every rank makes only its own contiguous block of ids; nothing global is built.
    """
    return generate(domain, n, layout, seed, part=(comm.Get_rank(), comm.Get_size()))


@dataclass
class Solution:
    """A solved problem, distributed: this rank's own particles and values.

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
    rank : int
    info : dict
        Summary numbers (identical on all ranks); see :meth:`summary`.
    """

    comm: object
    particles: Particles
    u: np.ndarray
    exact: np.ndarray | None
    f: np.ndarray
    h: np.ndarray
    petsc_index: np.ndarray
    info: dict = field(default_factory=dict)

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

    def summary(self) -> dict:
        return dict(self.info)


def _initial_radius(scheme: Scheme, spacing: float) -> float:
    """A first halo radius: h·ρ_max plus the expected reach of the interpolation rule."""
    rule = circle_rule(scheme.quadrature)
    h = scheme.kappa * spacing * rule.rho_max
    if scheme.interpolation == "lsq":
        k = scheme.neighbours + 8
    elif scheme.interpolation == "nearest3":
        k = 8
    else:
        k = 12
    return h + 1.5 * np.sqrt(k / np.pi) * spacing + spacing


def solve(
    comm,
    domain: Domain,
    problem: Problem,
    scheme: Scheme,
    particles: Particles,
    stages=None,
    log: Callable[[str], None] | None = None,
    rows_builder: Callable | None = None,
    label: str | None = None,
) -> Solution:
    """Partition, assemble and solve; collective over ``comm``.

    Parameters
    ----------
    comm : mpi4py communicator
    domain, problem, scheme
        What to solve and how.
    particles : Particles
        This rank's share of the particles, distributed in any way (e.g. from
        :func:`make_particles`, or a user's arrays via :func:`sphpetsc.from_arrays`).
    stages : sphpetsc.solver.Stages, optional
        Where to record stage times (a new one if omitted).
    log : callable, optional
        Progress messages (the CLI passes a rank-0 printer).
    rows_builder : callable, optional
        ``f(points, boundary, ids, rows, problem, spacing) -> LocalRows`` replacing the
        method's rows (used for the FD5 / P1-FEM baselines); its ``reach`` sizes the halo.
    label : str, optional
        Scheme name in the summary (default the scheme's).

    Returns
    -------
    Solution
    """
    from .solver import Stages, build_matrix, solve_system

    t_start = time.perf_counter()
    say = log or (lambda msg: None)
    stages = stages or Stages(comm)
    size = comm.Get_size()
    bounds = domain.bounds
    n_global_int = particles.n_interior
    _check_distributed(comm, particles)

    say(f"partition: {particles.n_interior} interior + {particles.n_boundary} boundary "
        f"particles on {size} rank(s) along the Morton curve")
    with stages("partition"):
        own, keys = parallel.partition(comm, particles, bounds)
        pidx, own_range = parallel.number_unknowns(comm, own)

    radius = _initial_radius(scheme, particles.spacing)
    rows_local: LocalRows | None = None
    for attempt in range(6):
        with stages("halo"):
            local = parallel.exchange_halo(comm, own, keys, pidx, own_range, radius, bounds)
        lp = local.particles
        if particles.layout == "user":
            _check_duplicates(comm, lp, local.n_own)
        rows = local.own_rows
        say(f"stencil: {len(rows)} rows on rank 0, halo radius {radius / particles.spacing:.2f}"
            f" dx (attempt {attempt + 1})")
        with parallel.collective_errors(comm):
            rows_local = _build_rows(stages, lp, rows, domain, problem, scheme, rows_builder)
        need = float(rows_local.reach.max()) if len(rows) else 0.0
        grow = comm.allreduce(need > radius, op=_lor())
        if not grow or size == 1:
            break
        radius = max(1.25 * need, 1.5 * radius)
    else:  # pragma: no cover - the reach is bounded by a few spacings
        raise RuntimeError("halo radius did not settle after 6 attempts")
    search_t = getattr(rows_local, "search_seconds", 0.0)
    _check_zero_rows(comm, rows_local, scheme if rows_builder is None else None)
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
    try:
        minfo = mat.getInfo()  # collective: every rank calls it
        u_int, sinfo = solve_system(mat, rows_local.rhs, own_range, n_global_int, stages)
    finally:
        mat.destroy()

    # values on own particles: solution inside, g on the boundary
    ownp = local.own
    u = np.empty(len(ownp))
    u[~ownp.boundary] = u_int
    u[ownp.boundary] = problem.boundary_values(ownp.points[ownp.boundary])
    exact = problem.exact_values(ownp.points)
    f = np.zeros(len(ownp))
    f[~ownp.boundary] = problem.rhs(ownp.points[~ownp.boundary])
    h = np.zeros(len(ownp))
    h[~ownp.boundary] = rows_local.h

    from mpi4py import MPI

    info = {
        "interior_particles": int(particles.n_interior),
        "boundary_particles": int(particles.n_boundary),
        "ranks": size,
        "layout": particles.layout,
        "spacing": particles.spacing,
        "solution": problem.name,
        "scheme": label or scheme.name,
        "scheme_parameters": scheme.as_dict() if rows_builder is None else {},
        "delta": None,
        "l2_error": None,
        "ksp_type": sinfo.ksp_type,
        "pc_type": sinfo.pc_type,
        "iterations": sinfo.iterations,
        "residual_norm": sinfo.residual_norm,
        "relative_residual": sinfo.residual_norm / sinfo.rhs_norm if sinfo.rhs_norm else 0.0,
        "converged_reason": sinfo.converged_reason,
        "nonzeros": int(minfo["nz_used"]),
        "mallocs": int(minfo["mallocs"]),
        "halo_radius_spacings": radius / particles.spacing,
        "halo_particles": comm.allreduce(len(lp) - local.n_own),
    }
    if exact is not None:
        inner = ~ownp.boundary
        e = np.abs(u[inner] - exact[inner])
        emax = comm.allreduce(float(e.max()) if e.size else 0.0, op=MPI.MAX)
        umax = comm.allreduce(float(np.abs(exact[inner]).max()) if e.size else 0.0, op=MPI.MAX)
        sq = comm.allreduce(float(np.sum(e**2)))
        info["delta"] = emax / umax if umax > 0 else emax
        info["l2_error"] = float(np.sqrt(domain.area * sq / n_global_int))
    times = stages.reduced()
    if search_t:
        st = comm.allreduce(search_t, op=MPI.MAX)
        times["neighbour search"] = times.get("neighbour search", 0.0) + st
        times["stencil"] = max(0.0, times["stencil"] - st)
    info["times"] = times
    info["wall_time"] = comm.allreduce(time.perf_counter() - t_start, op=MPI.MAX)
    info["peak_rss_mb"] = comm.allgather(round(_rss_mb(), 1))
    return Solution(comm, ownp, u, exact, f, h, pidx, info)


def _build_rows(stages, lp: Particles, rows, domain, problem, scheme, rows_builder
                ) -> LocalRows:
    if rows_builder is not None:
        with stages("stencil"):
            return rows_builder(lp.points, lp.boundary, lp.ids, rows, problem, lp.spacing)
    with stages("neighbour search"):
        itp = make_interpolator(scheme.interpolation, lp.points, lp.ids, lp.spacing,
                                scheme.degree, scheme.neighbours, bounds=domain.bounds)
    with stages("stencil"):
        out = assemble_rows(lp.points, lp.boundary, lp.ids, rows, domain, problem, scheme,
                            lp.spacing, interpolator=itp)
    out.search_seconds = itp.search_seconds
    return out


def _check_zero_rows(comm, rows: LocalRows, scheme: Scheme | None) -> None:
    """Refuse an exactly singular matrix: rows whose entries all (nearly) cancel.

    The paper's rule does this near ∂D on scattered nodes: with h_i shrunk, every
    quadrature point of particle i has the same three nearest particles, i itself among
    them, and the symmetric rule sums the linear interpolant's increments to zero.
    """
    from .solver import SolverError

    absrow = np.add.reduceat(np.abs(rows.data), rows.indptr[:-1]) if rows.nnz else np.zeros(0)
    absrow[np.diff(rows.indptr) == 0] = 0.0
    # relative to a typical row of this rank (rows are unit-scaled by default)
    ref = float(np.median(absrow)) if len(absrow) else 0.0
    nzero = comm.allreduce(int(np.count_nonzero(absrow <= 1e-10 * ref)))
    if nzero:
        hint = ""
        if scheme is not None and scheme.interpolation == "nearest3":
            hint = ("; the three-nearest rule (scheme 'paper') does this near ∂D on "
                    "scattered particles: use scheme 'robust' or 'lsq', or layout 'grid'")
        raise SolverError(f"singular matrix: {nzero} row(s) of −Δ_h vanish{hint}",
                          reason="SINGULAR_MATRIX")


def _lor():
    from mpi4py import MPI

    return MPI.LOR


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
    collective. Returns the path of the main file."""
    from .output import write_solution

    out = write_solution(path, solution.particles.points, solution.point_data(),
                         comm=solution.comm)
    solution.info["output"] = str(out)
    return str(out)

