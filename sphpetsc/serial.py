"""A serial reference solve with scipy: the whole method without MPI or PETSc.

Used by the tests of the numerical core and as the yardstick of the parallel solve.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse.linalg as spla

from .domain import Domain
from .errors import delta, l2_error
from .particles import Particles
from .problems import Problem
from .schemes import Scheme
from .stencil import LocalRows, assemble_rows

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


def assemble_serial(particles: Particles, domain: Domain, problem: Problem, scheme: Scheme,
                    workers: int = -1):
    """Assemble A = −Δ_h and b over all interior particles.

    Returns the scipy CSR matrix (N × N, interior numbering), b and the :class:`LocalRows`.
    """
    rows = np.flatnonzero(~particles.boundary)
    lr = assemble_rows(particles.points, particles.boundary, particles.ids, rows, domain,
                       problem, scheme, particles.spacing, workers=workers)
    # column j of the local CSR is a particle index; renumber to interior positions
    pos = np.full(len(particles), -1, dtype=np.int64)
    pos[rows] = np.arange(len(rows))
    mat = lr.to_scipy(len(particles))[:, rows]
    assert np.all(pos[lr.indices] >= 0)
    return mat.tocsr(), lr.rhs, lr


def solve_serial(particles: Particles, domain: Domain, problem: Problem, scheme: Scheme,
                 workers: int = -1) -> SerialSolution:
    """Assemble and solve with a sparse direct solver (SuperLU)."""
    mat, b, lr = assemble_serial(particles, domain, problem, scheme, workers)
    u = spla.spsolve(mat.tocsc(), b)
    if not np.all(np.isfinite(u)):
        raise FloatingPointError("serial solve produced non-finite values (singular matrix?)")
    pts = particles.points[lr.rows]
    exact = problem.exact_values(pts)
    d = delta(u, exact) if exact is not None else None
    l2 = l2_error(u, exact, domain.area) if exact is not None else None
    return SerialSolution(u, pts, particles.ids[lr.rows], exact, d, l2, lr)
