"""This rank's rows of −Δ_h on a halo that is grown until every row's reach fits inside
it, then the PETSc system they make: the steps :func:`sphpetsc.api.assemble` and
:meth:`sphpetsc.api.LinearSystem.update_positions` share.

The halo radius is checked after the rows are built (every row reports the reach it
depended on) and grown if any row needed more, so the answer never depends on the number
of ranks.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sphpetsc.collective import collective_errors
from sphpetsc.discretisation.baselines import Baseline
from sphpetsc.discretisation.quality import SMALL_SYSTEM, check_singular_rows
from sphpetsc.discretisation.schemes import Scheme
from sphpetsc.discretisation.stencil import (
    LocalRows,
    assemble_rows,
    replace_rows,
    scheme_interpolator,
)
from sphpetsc.parallel import partition as parallel
from sphpetsc.particles.container import Particles
from sphpetsc.pipeline.checks import check_duplicates, check_small
from sphpetsc.pipeline.flux import boundary_rows, condition_rows, flux_data, needs_conditions
from sphpetsc.pipeline.poor_rows import poor_rows

__all__ = [
    "Discretisation",
    "halo_and_rows",
    "initial_radius",
    "merge_rows",
    "method_rows",
    "petsc_columns",
    "petsc_system",
    "unit_diagonal",
]

Discretisation = Any  # a Scheme, or a Baseline (anything with ``local_rows``)

#: Halo attempts before giving up (the reach is bounded by a few spacings).
HALO_ATTEMPTS = 6


def initial_radius(disc: Discretisation, spacing: float) -> float:
    """The method's first halo radius (a user's own discretisation: 3 spacings, grown by
    the reach check if its rows reach further)."""
    if isinstance(disc, (Scheme, Baseline)):
        return disc.initial_halo_radius(spacing)
    return 3.0 * spacing


def halo_and_rows(comm, own: Particles, keys, pidx, own_range, radius: float,
                  disc: Discretisation, preconditioner, stages, problem, *,
                  check_dups: bool, say, cover=None):
    """The halo of radius ``radius`` around this rank's particles and their rows (and those
    of ``preconditioner``), the radius grown until every row's reach is inside it
    (collective). Returns (local particles, rows, preconditioner rows or None, radius,
    the :class:`~sphpetsc.pipeline.flux.ConditionRows` or None).

    A problem with conditions (:func:`~sphpetsc.pipeline.flux.needs_conditions`) has its
    rows made by :func:`~sphpetsc.pipeline.flux.condition_rows`, and the reach of the own
    flux particles' rows and of every own particle's gradient fit joins the check.

    When the radius grows, only the rows whose reach passed it are built again on the
    larger halo: a row whose reach was inside the radius it was built with is the row a
    holder of all particles builds (``LocalRows.reach``), so it is kept (its columns mapped
    to the new halo).
    """
    from mpi4py import MPI

    domain = own.domain
    size = comm.Get_size()
    rows_p = None
    cond = None
    conditional = needs_conditions(problem, own)
    prev = None  # (local, rows_local, rows_p, redo) of the attempt before
    for attempt in range(HALO_ATTEMPTS):
        with stages("halo"):
            local = parallel.exchange_halo(comm, own, keys, pidx, own_range, radius,
                                           domain.bounds, cover=cover)
        lp = local.particles
        if check_dups:
            check_duplicates(comm, lp, local.n_own)
        rows = local.own_rows
        todo = rows if prev is None else rows[prev[3]]
        say(f"stencil: {len(todo)} rows on rank 0, halo radius {radius / own.spacing:.2f}"
            f" dx (attempt {attempt + 1})")
        with collective_errors(comm):
            built = built_p = None
            fd = flux_data(problem, lp)[0] if conditional else None
            if prev is None or len(todo):
                built = method_rows(disc, stages, lp, todo, domain, problem, fd=fd)
                if preconditioner is not None:
                    built_p = method_rows(preconditioner, stages, lp, todo, domain, problem,
                                          tag="pmat ")
            if prev is None:
                rows_local, rows_p = built, built_p
            else:
                old_local, old_rows, old_p, redo = prev
                rows_local = merge_rows(old_rows, old_local.particles, built, lp, redo)
                if preconditioner is not None:
                    rows_p = merge_rows(old_p, old_local.particles, built_p, lp, redo)
            extra = np.zeros(0)
            if conditional:
                cond, extra = boundary_rows(lp, local.n_own, fd, disc)
        reach = rows_local.reach
        if preconditioner is not None and len(rows):
            reach = np.maximum(reach, rows_p.reach)
        need = float(reach.max()) if len(rows) else 0.0
        if len(extra):
            need = max(need, float(extra.max()))
        grow = comm.allreduce(need > radius, op=MPI.LOR)
        if not grow or size == 1:
            break
        prev = (local, rows_local, rows_p, reach > radius)
        radius = max(1.25 * need, 1.1 * radius)
    else:  # pragma: no cover - the reach is bounded by a few spacings
        raise RuntimeError(f"halo radius did not settle after {HALO_ATTEMPTS} attempts")
    return local, rows_local, rows_p, radius, cond


def merge_rows(old: LocalRows, old_lp: Particles, new: LocalRows | None, lp: Particles,
               redo: np.ndarray) -> LocalRows:
    """The rows of ``old`` (built on the halo ``old_lp``), with those where ``redo`` replaced
    by ``new`` (built for them, in order, on the larger halo ``lp``); columns refer to
    ``lp``."""
    # every particle of the smaller halo is in the larger one: find it by id
    order = np.argsort(lp.ids, kind="stable")
    where = order[np.searchsorted(lp.ids, old_lp.ids, sorter=order)]
    # old's columns in the larger halo's numbering, written over old's own (old is not
    # used again), then the redone rows spliced in, in old's own arrays: the rows' size
    old.indices = petsc_columns(where, old.indices, old.indices.dtype)
    merged = replace_rows(old, np.flatnonzero(redo), new, in_place=True)
    merged.search_seconds = (getattr(old, "search_seconds", 0.0)
                             + (getattr(new, "search_seconds", 0.0) if new is not None else 0.0))
    return merged


def method_rows(disc: Discretisation, stages, lp: Particles, rows, domain, problem,
                tag: str = "", fd=None) -> LocalRows:
    """This rank's rows: a baseline's, or the scheme's stencil (search timed apart); stage
    names start with ``tag``. With ``fd`` (the particles'
    :class:`~sphpetsc.discretisation.conditions.FluxData`) the rows of a problem with
    conditions (:func:`~sphpetsc.pipeline.flux.condition_rows`)."""
    if fd is not None and isinstance(disc, Scheme):
        def stencil(pr):
            return method_rows(disc, stages, lp, rows, domain, pr, tag)

        return condition_rows(lp, rows, domain, problem, disc, stencil, fd)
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


def petsc_system(comm, stages, local, rows_local: LocalRows, rows_p, own_range,
                 n_global_int: int, disc: Discretisation, preconditioner, radius: float,
                 singular: bool = False):
    """The checks of the rows, then A, b (and P) in PETSc (collective). Returns
    (A, b, P or None, the matrix and halo numbers of the summary). ``singular``: A has
    the constant null space on purpose (all-Neumann), so the small-system rank check,
    which would refuse it, is skipped."""
    from mpi4py import MPI
    from petsc4py import PETSc

    from sphpetsc.petsc.solver import build_matrix

    lp = local.particles
    search_t = getattr(rows_local, "search_seconds", 0.0)
    check_singular_rows(rows_local, disc, comm)
    poor = poor_rows(comm, rows_local, lp)
    with stages("assembly"):
        # the columns as PETSc rows, in PETSc's index type and in place where the rows
        # already are (no second array of the largest size), and our copies of the rows
        # freed once PETSc holds them: they would otherwise double this stage's peak
        cols = petsc_columns(local.petsc_index, rows_local.indices, PETSc.IntType)
        rows_local.indices = None
        mat = build_matrix(comm, own_range, n_global_int, rows_local.indptr, cols,
                           rows_local.data)
        del cols
        rows_local.data = None
        b = mat.createVecLeft()
        b.setArray(rows_local.rhs)
        pmat = None
        if preconditioner is not None:
            unit_diagonal(rows_p)
            pcols = local.petsc_index.astype(PETSc.IntType)[rows_p.indices]
            pmat = build_matrix(comm, own_range, n_global_int, rows_p.indptr, pcols,
                                rows_p.data)
            del pcols
    small_cond = None
    if n_global_int <= SMALL_SYSTEM and not singular:  # rows may depend on each other
        small_cond = check_small(comm, mat, disc)
    minfo = mat.getInfo()  # collective: every rank calls it
    # the interpolator's search, timed inside the stencil stage (collective on every rank:
    # a rank without rows has no search time but must reduce all the same)
    st = comm.allreduce(search_t, op=MPI.MAX)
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


#: Entries mapped per step by :func:`petsc_columns` (bounds its temporaries).
COLUMN_CHUNK = 1 << 20


def petsc_columns(petsc_index: np.ndarray, indices: np.ndarray, dtype) -> np.ndarray:
    """``petsc_index[indices]`` as ``dtype``: written over ``indices`` itself, a chunk at a
    time, when it already has that type (the stencil's int32 columns), else a new array.

    Examples
    --------
    >>> idx = np.array([2, 0, 1], dtype=np.int32)
    >>> out = petsc_columns(np.array([10, 11, 12]), idx, np.int32)
    >>> out.tolist(), out is idx
    ([12, 10, 11], True)
    """
    table = petsc_index.astype(dtype, copy=False)
    if indices.dtype != np.dtype(dtype) or not indices.flags.writeable:
        return table[indices]
    for lo in range(0, len(indices), COLUMN_CHUNK):
        part = indices[lo:lo + COLUMN_CHUNK]
        part[...] = table[part]
    return indices


def unit_diagonal(rows: LocalRows) -> None:
    """Scale each row (in place) so that its diagonal entry is 1: a preconditioning matrix
    of another discretisation then matches A's unit-diagonal rows."""
    counts = np.diff(rows.indptr)
    row_of = np.repeat(np.arange(len(rows.rows)), counts)
    on_diag = rows.indices == rows.rows[row_of]
    diag = np.ones(len(rows.rows))
    diag[row_of[on_diag]] = rows.data[on_diag]
    rows.data = rows.data / np.repeat(np.abs(diag), counts)
