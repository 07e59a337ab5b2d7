"""A rank's rows of a problem with conditions: Neumann and Robin (*flux*) particles,
particles a user flagged Dirichlet, per-tag Dirichlet data, a coefficient k or c.

The stencil (:func:`sphpetsc.discretisation.stencil.assemble_rows`) builds the rows of
−Δu = −f with every boundary particle known. It is given a problem whose g is each known
particle's datum and :data:`SENTINEL` at flux particles and at quadrature nodes on a flux
part of ∂D, so a row that used a value it must not shows it in its right-hand side: those
rows, and every row when k varies, are made again from conditioned fits
(:func:`sphpetsc.discretisation.conditions.interior_rows`), in which each flux
neighbour enters by its condition. Each own flux particle gets its row
u_b − P̃_b(x_b) (:func:`~sphpetsc.discretisation.conditions.flux_rows`), kept apart from
the PETSc system: the KSP sees the interior block alone and u_b follows after the solve
(docs/results/boundary_conditions/boundary_conditions.md).

With a constant k the equation is divided by k, −Δu + (c/k) u = −f/k, so the stencil's
rows are kept and c/k joins their diagonal. Everything here is numpy on one rank's
particles (own and halo).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import scipy.sparse as sp

from sphpetsc.discretisation.conditions import (
    FluxData,
    RowBlock,
    flux_rows,
    gradients,
    interior_rows,
)
from sphpetsc.discretisation.schemes import Scheme
from sphpetsc.discretisation.stencil import LocalRows, replace_rows
from sphpetsc.geometry.protocol import boundary_info
from sphpetsc.particles.container import Particles
from sphpetsc.problems.conditions import Dirichlet, is_number
from sphpetsc.problems.problem import Problem
from sphpetsc.problems.symbolic import has_step

__all__ = ["SENTINEL", "ConditionRows", "boundary_rows", "check_pairing",
           "condition_rows", "flux_data", "harmonic_means", "needs_conditions", "variable_k"]

#: g given to the stencil where no value is known: a row that used it has a NaN b_i,
#: whatever its coefficient (a large number times a tiny coefficient hid in a finite b:
#: 1e30 leaked at 40,000 particles).
SENTINEL = float("nan")

#: Interpolations whose fits can take a condition as datum.
_FLUX_READY = ("lsq", "lsqp")


def needs_conditions(problem: Problem, particles: Particles) -> bool:
    """Whether the rows need this module: anything but Δu = f with u = g everywhere.

    A problem with ``bc`` only of plain Dirichlet, k and c unset and no flagged
    particles takes the stencil's rows as they are (the same numbers as before)."""
    return not problem.is_laplace or particles.dirichlet is not None


def variable_k(problem: Problem) -> bool:
    """Whether k may vary in space (anything but unset or a number)."""
    return not (problem.k is None or is_number(problem.k))


def check_pairing(problem: Problem, disc, has_flux: bool) -> None:
    """Refuse, with one line, a discretisation that cannot carry these conditions.

    Raises
    ------
    ValueError
        Flux conditions with a scheme whose fits cannot take them (``paper``,
        ``robust``) or with a baseline; a variable k with a per-node scheme, unless it is
        an expression with a step in the flux form (where no form converges: the k
        inclusion; a smooth k in the flux form gave lsq order 0.63,
        docs/results/boundary_conditions/boundary_conditions.md).
    """
    name = getattr(disc, "name", "?")
    if not isinstance(disc, Scheme):
        if not problem.is_laplace:
            raise ValueError(f"the baseline {name} solves Δu = f with u = g only; use a "
                             "scheme (lsq4p, lsq) for Neumann/Robin conditions, k or c")
        return
    if has_flux and disc.interpolation not in _FLUX_READY:
        raise ValueError(f"scheme {name} cannot carry Neumann or Robin rows (its "
                         f"{disc.interpolation} interpolation has no least-squares fit); "
                         "use lsq4p, lsq6p or lsq")
    if (variable_k(problem) and disc.interpolation != "lsqp"
            and not (problem.k_form == "flux" and has_step(getattr(problem.k, "expression",
                                                                    None)))):
        raise ValueError(f"a variable k needs one fit per particle (lsq4p, lsq6p); scheme "
                         f"{name} fits per node and takes a constant k, or a k with a step "
                         "in the flux form (a smooth k in the flux form: order 0.6 for lsq)")


@dataclass
class ConditionRows:
    """What a rank keeps of the conditions after its rows are made.

    Attributes
    ----------
    fd : FluxData
        Every local particle's condition (own, then halo).
    flux : RowBlock
        The rows of the own flux particles, columns local interior particles.
    k : ndarray
        k at the local particles.
    """

    fd: FluxData
    flux: RowBlock
    k: np.ndarray


@dataclass(frozen=True)
class _StencilProblem:
    """What the stencil reads of a problem (f and g at points), unchecked: g may be
    :data:`SENTINEL`."""

    f: object
    g: object
    name: str

    def rhs(self, points: np.ndarray) -> np.ndarray:
        return self.f(*np.asarray(points, dtype=float).T)

    def boundary_values(self, points: np.ndarray) -> np.ndarray:
        return self.g(*np.asarray(points, dtype=float).T)

    def exact_values(self, points: np.ndarray) -> None:
        return None


def _stencil_problem(problem: Problem, lp: Particles, fd: FluxData, domain,
                     k_scale: float) -> _StencilProblem:
    """``problem`` as the stencil must see it: g is a known particle's datum, the
    condition's g at a Dirichlet part of ∂D, :data:`SENTINEL` at flux particles and flux
    parts; f is divided by the constant k."""
    from scipy.spatial import cKDTree

    tree = cKDTree(lp.points)
    conds = problem.conditions(lp.tag_names) if lp.tag_names else ()
    flux_tag = np.array([not isinstance(c, Dirichlet) for c in conds], dtype=bool)

    def g(*cols):
        pts = np.column_stack([np.atleast_1d(c) for c in cols]).astype(float)
        out = np.empty(len(pts))
        dist, j = tree.query(pts)
        hit = (dist == 0.0) & (fd.known[j] | fd.flux[j])
        out[hit] = np.where(fd.flux[j[hit]], SENTINEL, fd.data[j[hit]])
        rest = np.flatnonzero(~hit)
        if len(rest):  # quadrature nodes on ∂D: by the part they lie on
            if not len(conds):
                out[rest] = problem.boundary_values(pts[rest])
                return out
            info = boundary_info(domain, pts[rest])
            tag = np.asarray(info.tags).astype(np.int64)
            ct = np.asarray(info.corner_tags).astype(np.int64)
            # the corner rule of Problem.particle_conditions: a Dirichlet side wins
            wins = (ct >= 0) & flux_tag[tag] & ~flux_tag[np.maximum(ct, 0)]
            tag[wins] = ct[wins]
            val = np.full(len(rest), SENTINEL)
            for t in np.unique(tag[~flux_tag[tag]]):
                sel = tag == t
                val[sel] = problem.condition_values(conds[t], pts[rest][sel])
            out[rest] = val
        return out

    def f(*cols):
        return problem.rhs(np.column_stack(cols)) / k_scale

    return _StencilProblem(f, g, problem.name)


def _to_local(block: RowBlock, n: int, h: np.ndarray, reach: np.ndarray,
              scale: np.ndarray) -> LocalRows:
    """A :class:`RowBlock` as CSR rows (columns sorted, duplicates summed)."""
    ok = block.cols >= 0
    r = np.broadcast_to(np.arange(len(block.rows))[:, None], block.cols.shape)[ok]
    m = sp.csr_matrix((block.vals[ok], (r, block.cols[ok])), shape=(len(block.rows), n))
    m.sum_duplicates()
    m.sort_indices()
    return LocalRows(block.rows, m.indptr.astype(np.int64), m.indices.astype(np.int64),
                     m.data, block.rhs, h, reach, scale)


def _add_diagonal(rows: LocalRows, extra: np.ndarray, n: int) -> LocalRows:
    """``rows`` (columns into ``n`` particles) with ``extra`` (m,) added to each row's
    diagonal entry (made if absent)."""
    shape = (len(rows.rows), n)
    m = sp.csr_matrix((rows.data, rows.indices, rows.indptr), shape=shape)
    m = (m + sp.csr_matrix((extra, (np.arange(shape[0]), rows.rows)), shape=shape)).tocsr()
    m.sort_indices()
    return replace(rows, indptr=m.indptr.astype(rows.indptr.dtype),
                   indices=m.indices.astype(np.int64), data=m.data)


def harmonic_means(problem: Problem, centres: np.ndarray, h: np.ndarray, nodes: np.ndarray,
                   k_centres: np.ndarray) -> np.ndarray:
    """k̄_ij = 2 k_i k(x_ij)/(k_i + k(x_ij)) between each centre and its quadrature nodes
    x_ij = x_i + h_i ξ_j (the flux form's k, :func:`~sphpetsc.discretisation.conditions.\
interior_rows`): (m, P)."""
    q = centres[:, None, :] + h[:, None, None] * nodes[None, :, :]
    kn = problem.k_values(q.reshape(-1, q.shape[2])).reshape(q.shape[:2])
    ki = k_centres[:, None]
    return 2.0 * ki * kn / (ki + kn)


def flux_data(problem: Problem, lp: Particles) -> tuple[FluxData, np.ndarray]:
    """Every local particle's condition as the fits need it, and k there.

    Raises
    ------
    ValueError
        An unknown tag, particles without tags, k ≤ 0 somewhere (naming the point).
    """
    pts = lp.points
    pc = problem.particle_conditions(lp)
    kv = problem.k_values(pts, lp.ids)
    nrm = lp.normals if lp.normals is not None else np.zeros(pts.shape)
    return FluxData.from_conditions(pc.kind, pc.data, pc.alpha, nrm, kv), kv


def condition_rows(lp: Particles, rows: np.ndarray, domain, problem: Problem,
                   scheme: Scheme, stencil, fd: FluxData) -> LocalRows:
    """The rows ``rows`` (interior particles of the local set ``lp``) of the problem with
    its conditions (module docstring).

    Parameters
    ----------
    lp : Particles
        This rank's own particles and its halo.
    rows : ndarray
        The interior particles whose rows to make.
    domain, problem, scheme
    stencil : callable
        ``stencil(problem)`` → the stencil's :class:`LocalRows` of ``rows`` for a
        problem (the pipeline's :func:`~sphpetsc.pipeline.rows.method_rows`).
    fd : FluxData
        :func:`flux_data` of ``lp``.

    Returns
    -------
    LocalRows
        Scaled as the stencil's rows; ``scale`` is each row's factor of f in b.
    """
    pts, ids, kv = lp.points, lp.ids, fd.k
    varying = variable_k(problem)
    k0 = 1.0 if varying or problem.k is None else float(problem.k)
    lr = stencil(_stencil_problem(problem, lp, fd, domain, k0))
    rows = np.asarray(rows, dtype=np.int64)
    c = problem.c_values(pts[rows]) if problem.c is not None else None
    if varying:  # the stencil's rows are of Δ: every row is made here
        redo = np.arange(len(rows))
    else:
        redo = np.flatnonzero(~np.isfinite(lr.rhs))
    keep = np.setdiff1d(np.arange(len(rows)), redo)
    scale = (lr.scale if lr.scale is not None else np.ones(len(rows))) / k0
    if c is not None and len(keep):  # −Δu + (c/k) u: c/k joins the kept rows' diagonal
        extra = np.zeros(len(rows))
        extra[keep] = scale[keep] * c[keep]
        lr = _add_diagonal(lr, extra, len(pts))
    lr = replace(lr, scale=scale)
    if not len(redo):
        return lr
    nodes, wq = scheme.row_nodes()  # the circle or the ball rule, by the scheme's dim
    sel = rows[redo]
    kgrad = kmeans = None
    if varying and problem.k_form == "flux":
        kmeans = harmonic_means(problem, pts[sel], lr.h[redo], nodes, kv[sel])
    elif varying:
        kgrad = problem.k_gradient_values(pts[sel])
        if kgrad is None:  # k given as a callable or per particle: the fit's ∇k
            plain = FluxData.from_conditions(np.full(len(pts), -1), fd.data, fd.alpha,
                                             fd.normals, kv)
            kgrad = gradients(pts, ids, kv, plain, scheme.degree, scheme.neighbours, at=sel)
    blk = interior_rows(pts, ids, sel, lr.h[redo], fd, problem.rhs(pts[sel]), nodes, wq,
                        scheme.degree, scheme.neighbours, scheme.interpolation == "lsqp",
                        k_gradient=kgrad, c=None if c is None else c[redo], k_means=kmeans)
    sub = _to_local(blk, len(pts), lr.h[redo], np.maximum(lr.reach[redo], blk.reach),
                    lr.h[redo] ** 2 / (kv[sel] * np.abs(wq).sum()))
    return replace_rows(replace(lr, quality=None), redo, sub)


def boundary_rows(lp: Particles, n_own: int, fd: FluxData, scheme: Scheme
                  ) -> tuple[ConditionRows, np.ndarray]:
    """The own flux particles' rows, and the reach every own particle's gradient and
    flux row need (the halo check takes both)."""
    from sphpetsc.fit.least_squares import nearest_neighbours

    pts, ids = lp.points, lp.ids
    fr = flux_rows(pts, ids, fd, scheme.degree, scheme.neighbours, at=np.arange(n_own))
    reach = np.zeros(0)
    if n_own:
        k = min(len(pts), scheme.neighbours + 1)
        _, dist = nearest_neighbours(pts, pts[:n_own], k, ids=ids)
        reach = dist[:, -1]
    if len(fr.rows):
        reach = np.concatenate([reach, fr.reach])
    return ConditionRows(fd, fr, fd.k), reach
