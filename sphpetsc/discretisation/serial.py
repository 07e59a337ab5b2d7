"""A serial reference solve with scipy: the whole method without MPI or PETSc.

The same arguments in the same order as :func:`sphpetsc.solve` —
``solve_serial(particles, problem, scheme=None)`` — with the particles held whole. Used by
the tests of the numerical core and as the yardstick of the parallel solve.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse.linalg as spla

from sphpetsc.discretisation.quality import (
    SMALL_SYSTEM,
    check_singular_rows,
    check_small_system,
)
from sphpetsc.discretisation.schemes import Scheme, get_scheme
from sphpetsc.discretisation.stencil import LocalRows, assemble_rows
from sphpetsc.particles.container import Particles
from sphpetsc.problems.errors import delta, l2_error
from sphpetsc.problems.problem import Problem

__all__ = ["SerialSolution", "assemble_serial", "solve_serial"]


@dataclass
class SerialSolution:
    """Interior values u (in the order of ``particles.interior``) and their errors."""

    u: np.ndarray
    points: np.ndarray
    ids: np.ndarray
    exact: np.ndarray | None
    delta: float | None
    l2_error: float | None
    rows: LocalRows


def _rows(particles: Particles, problem: Problem, scheme: Any, workers: int) -> LocalRows:
    if particles.domain is None:
        raise ValueError("particles have no domain: make them with generate or from_arrays")
    rows = np.flatnonzero(~particles.boundary)
    scheme = get_scheme() if scheme is None else scheme
    if not isinstance(scheme, Scheme):  # a baseline (fd5, p1fem)
        return scheme.local_rows(particles.points, particles.boundary, particles.ids, rows,
                                 problem, particles.spacing)
    return assemble_rows(particles.points, particles.boundary, particles.ids, rows,
                         particles.domain, problem, scheme, particles.spacing, workers=workers)


def assemble_serial(particles: Particles, problem: Problem, scheme: Any = None,
                    workers: int = -1):
    """Assemble A = −Δ_h and b over all interior particles.

    Returns the scipy CSR matrix (N × N, interior numbering), b and the :class:`LocalRows`.
    """
    lr = _rows(particles, problem, scheme, workers)
    # column j of the local CSR is a particle index; renumber to interior positions
    mat = lr.to_scipy(len(particles))[:, lr.rows]
    return mat.tocsr(), lr.rhs, lr


def solve_serial(particles: Particles, problem: Problem, scheme: Any = None,
                 workers: int = -1) -> SerialSolution:
    """Assemble and solve with a sparse direct solver (SuperLU).

    Parameters
    ----------
    particles : Particles
        The whole set (it carries its domain).
    problem : Problem
    scheme : Scheme or Baseline, optional
        Default: the default preset.
    workers : int
        Threads of the KD-tree queries (−1: all cores).

    Raises
    ------
    FloatingPointError
        If the solve produced non-finite values (a singular matrix).
    """
    mat, b, lr = assemble_serial(particles, problem, scheme, workers=workers)
    disc = get_scheme() if scheme is None else scheme
    check_singular_rows(lr, disc)
    if mat.shape[0] <= SMALL_SYSTEM:
        check_small_system(mat.toarray(), disc)
    u = spla.spsolve(mat.tocsc(), b)
    if not np.all(np.isfinite(u)):
        raise FloatingPointError("serial solve produced non-finite values (singular matrix?)")
    pts = particles.points[lr.rows]
    exact = problem.exact_values(pts)
    d = delta(u, exact) if exact is not None else None
    l2 = l2_error(u, exact, particles.domain.area) if exact is not None else None
    return SerialSolution(u, pts, particles.ids[lr.rows], exact, d, l2, lr)
