""":func:`assemble`: particles → partition along the Morton curve → halo → rows of −Δ_h
(the scheme's stencil, or a baseline's rows) → PETSc MPIAIJ, as a :class:`LinearSystem`;
and :func:`solve`, assemble and solve in one call."""

from __future__ import annotations

import time
from dataclasses import replace
from typing import Callable

import numpy as np

from sphpetsc.discretisation.baselines import Baseline
from sphpetsc.discretisation.schemes import NONZEROS_PER_ROW, Scheme, get_scheme
from sphpetsc.parallel import partition as parallel
from sphpetsc.particles.container import Particles
from sphpetsc.pipeline.checks import (
    check_arguments,
    check_distributed,
    check_scale,
    comm_of,
)
from sphpetsc.pipeline.flux import check_pairing, needs_conditions
from sphpetsc.pipeline.rows import Discretisation, halo_and_rows, initial_radius, petsc_system
from sphpetsc.pipeline.solution import Solution
from sphpetsc.pipeline.system import LinearSystem
from sphpetsc.problems.problem import Problem

__all__ = ["assemble", "known_flagged", "nonzeros_per_row", "solve"]


def nonzeros_per_row(disc: Discretisation) -> float:
    """The method's stencil size for the memory guard (a user's own discretisation: that
    of ``lsq``, a fair guess)."""
    if isinstance(disc, (Scheme, Baseline)):
        return disc.nonzeros_per_row
    return NONZEROS_PER_ROW["lsq"]


def assemble(particles: Particles, problem: Problem, scheme: Discretisation | None = None, *,
             preconditioner: Discretisation | None = None, stages=None,
             log: Callable[[str], None] | None = None) -> LinearSystem:
    """Partition the particles, build this rank's rows of −Δ_h and the PETSc system;
    collective over the particles' communicator.

    Parameters
    ----------
    particles : Particles
        This rank's share, distributed in any way (from :func:`sphpetsc.make_particles`, or
        a user's arrays via :func:`sphpetsc.from_arrays`); it carries the communicator and
        domain.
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

    check_arguments(particles, problem, scheme, preconditioner)
    t_start = time.perf_counter()
    comm = comm_of(particles)
    if particles.domain is None:
        raise ValueError("particles have no domain: make them with make_particles or "
                         "from_arrays (or pass domain= to Particles)")
    disc = get_scheme() if scheme is None else scheme
    domain = particles.domain
    dim = int(getattr(domain, "dim", 2))
    if isinstance(disc, Scheme):  # the scheme in the domain's dimension (its 3D preset)
        disc = disc.in_dimension(dim)
    if isinstance(preconditioner, Scheme):
        preconditioner = preconditioner.in_dimension(dim)
    say = log or (lambda msg: None)
    stages = stages or Stages(comm)
    size = comm.Get_size()
    particles = known_flagged(comm, particles)
    conditional = needs_conditions(problem, particles)
    if conditional:
        _check_conditions(comm, particles, problem, disc, preconditioner)
    n_global_int = particles.n_interior
    check_distributed(comm, particles)
    check_scale(comm, particles.n_interior, particles.n_boundary, nonzeros_per_row(disc),
                dim=dim)

    say(f"partition: {particles.n_interior} interior + {particles.n_boundary} boundary "
        f"particles on {size} rank(s) along the Morton curve")
    with stages("partition"):
        own, keys = parallel.partition(comm, particles, domain.bounds)
        pidx, own_range = parallel.number_unknowns(comm, own)

    radius = initial_radius(disc, particles.spacing)
    local, rows_local, rows_p, radius, cond = halo_and_rows(
        comm, own, keys, pidx, own_range, radius, disc, preconditioner, stages, problem,
        check_dups=particles.layout == "user", say=say)
    singular = False  # every part of ∂D a flux one, no Robin, c = 0: u up to a constant
    if cond is not None:
        from mpi4py import MPI

        fd = cond.fd
        anchored = bool(np.any(fd.known[:local.n_own]) or np.any(fd.alpha[:local.n_own] > 0))
        anchored = comm.allreduce(anchored, op=MPI.LOR)
        c_zero = problem.c is None or (np.isscalar(problem.c) and float(problem.c) == 0.0)
        singular = bool(not anchored and c_zero)
    mat, b, pmat, meta = petsc_system(comm, stages, local, rows_local, rows_p, own_range,
                                      n_global_int, disc, preconditioner, radius,
                                      singular=singular)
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
    if cond is not None:
        meta["flux_particles"] = comm.allreduce(len(cond.flux.rows))
        meta["null_space"] = singular
    return LinearSystem(mat, b, local.own, pidx, own_range, problem, disc, P=pmat,
                        h=rows_local.h, stages=stages, meta=meta, t_start=t_start,
                        scale=rows_local.scale, preconditioner=preconditioner,
                        keys=keys, radius=radius, local=local, conditions=cond)


def known_flagged(comm, particles: Particles) -> Particles:
    """``particles`` with the interior particles a user flagged Dirichlet (a free
    surface) counted as boundary particles: their values are known, not unknowns."""
    from mpi4py import MPI

    if particles.dirichlet is None:
        return particles
    extra = np.asarray(particles.dirichlet, dtype=bool) & ~particles.boundary
    n = comm.allreduce(int(np.count_nonzero(extra)), op=MPI.SUM)
    if not n:
        return particles
    return replace(particles, boundary=particles.boundary | extra,
                   n_interior=particles.n_interior - n, n_boundary=particles.n_boundary + n)


def _check_conditions(comm, particles: Particles, problem: Problem, disc,
                      preconditioner) -> None:
    """One line, on every rank, for conditions this assembly cannot take."""
    from mpi4py import MPI

    from sphpetsc.collective import collective_errors

    with collective_errors(comm):
        if particles.n_boundary and particles.tags is None and problem.bc:
            raise ValueError("these particles carry no boundary tags, so --bc/bc= cannot "
                             "name their parts (give tags with the particles, or a domain "
                             "that tags them)")
        problem.conditions(particles.tag_names)  # an unknown tag: one line
        has_flux = any(c.kind != "dirichlet" for c in problem.conditions(
            particles.tag_names)) if particles.tag_names else False
        has_flux = comm.allreduce(has_flux, op=MPI.LOR)
        check_pairing(problem, disc, has_flux)
        if preconditioner is not None:
            raise ValueError("preconditioner= takes Δu = f with u = g only (its rows "
                             "have no Neumann/Robin rows, k or c)")
        if particles.n_boundary:
            problem.k_values(particles.points, particles.ids)  # k ≤ 0: naming a point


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
    check_arguments(particles, problem, scheme, preconditioner)
    with assemble(particles, problem, scheme, preconditioner=preconditioner, stages=stages,
                  log=log) as system:
        return system.solve(petsc_options=petsc_options)
