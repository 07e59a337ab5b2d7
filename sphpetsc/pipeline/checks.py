"""The pipeline's checks of its input, each collective so that every rank raises alike:
argument types, scale (memory and index range), distributed counts, duplicates across
ranks, and the dense rank check of a small system."""

from __future__ import annotations

from typing import Any

import numpy as np

from sphpetsc.collective import collective_errors
from sphpetsc.discretisation.quality import check_small_system
from sphpetsc.discretisation.schemes import Scheme
from sphpetsc.particles.container import Particles
from sphpetsc.particles.validation import find_duplicates
from sphpetsc.problems.problem import Problem

__all__ = [
    "check_arguments",
    "check_distributed",
    "check_duplicates",
    "check_scale",
    "check_small",
    "comm_of",
]


def comm_of(particles: Particles) -> Any:
    """The particles' communicator, or ``MPI.COMM_SELF`` if they carry none."""
    if particles.comm is not None:
        return particles.comm
    from mpi4py import MPI

    return MPI.COMM_SELF


def check_arguments(particles, problem, scheme, preconditioner) -> None:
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


def check_scale(comm, n_interior: int, n_boundary: int | None, nnz_per_row: float,
                dim: int = 2) -> None:
    """Refuse, before allocating, a run that cannot fit in this machine's memory or whose
    numbers PETSc's integers cannot hold (collective: every rank raises alike).

    ``nnz_per_row`` is the method's stencil size; ``n_boundary`` None guesses the unit
    square's 4·sqrt(n_interior); ``dim`` 3 takes the 3D memory model.
    """
    from mpi4py import MPI
    from petsc4py import PETSc

    from sphpetsc.pipeline import memory

    node = comm.Split_type(MPI.COMM_TYPE_SHARED)
    here = node.Get_size()
    node.Free()
    with collective_errors(comm):
        nb = 4 * int(np.sqrt(n_interior)) if n_boundary is None else n_boundary
        memory.check_index_range(n_interior + nb, index_dtype=PETSc.IntType)
        est = memory.estimate_peak_mb(n_interior, comm.Get_size(), nnz_per_row=nnz_per_row,
                                      n_boundary=nb, dim=dim)
        memory.check_fits(est, comm.Get_size(), ranks_here=here)


def check_distributed(comm, particles: Particles) -> None:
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


def check_duplicates(comm, lp: Particles, n_own: int) -> None:
    """No two particles of this rank's halo (one of them own) coincide (collective)."""
    pairs = find_duplicates(lp.points, 1e-9 * lp.spacing)
    bad = pairs[(pairs < n_own).any(axis=1)] if len(pairs) else pairs
    nbad = comm.allreduce(len(bad))
    if nbad:
        raise ValueError(
            f"{nbad} pair(s) of duplicate particles (closer than 1e-9 of the spacing) across "
            "ranks' shares; remove the duplicates"
        )


def check_small(comm, mat, disc) -> float:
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
