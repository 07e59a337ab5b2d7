"""What the stencil asks of an interpolation rule: the :class:`Interpolator` protocol.

Every rule answers the same question, *query point q is Σ_m c_m u_m over these particles
m*, in one shape (:class:`Interpolation`): for Q queries, ``indices (Q, M)`` into the
source particles and ``coefficients (Q, M)``, with a ``reach (Q,)`` per query: a holder of
every particle within ``reach`` of q gets the same answer as one holding every particle
(the parallel layer sizes its halo by it).
"""

from __future__ import annotations

from typing import NamedTuple, Protocol, runtime_checkable

import numpy as np

from sphpetsc.fit.monomials import n_monomials

__all__ = ["Interpolation", "Interpolator", "RowKernel", "RowSums", "check_fit_arguments",
           "grouped_queries"]


class Interpolation(NamedTuple):
    """Interpolation of Q query points from source particles."""

    indices: np.ndarray  #: (Q, M) int64 indices into the source particles
    coefficients: np.ndarray  #: (Q, M) float64, each row sums to 1
    reach: np.ndarray  #: (Q,) radius around each query that the answer depends on


class RowKernel(Protocol):
    """Whole rows of −Δ_h in one pass (the compiled per-node rule): see
    :meth:`sphpetsc.fit.compiled.CompiledLeastSquares.assemble_chunk`."""

    def __call__(self, rows: np.ndarray, xr: np.ndarray, q: np.ndarray, valid: np.ndarray,
                 w: np.ndarray, diag: np.ndarray, scale: np.ndarray | None,
                 is_bnd: np.ndarray, gvals: np.ndarray) -> tuple:
        ...


class RowSums(Protocol):
    """Σ_j w_j c(q_j) over each centre's valid queries, one functional per row (the 3D
    per-particle fits): see :meth:`sphpetsc.fit.per_particle.PerParticleLeastSquares.row_sums`."""

    def __call__(self, centres: np.ndarray, q: np.ndarray, valid: np.ndarray,
                 w: np.ndarray) -> tuple:
        ...


@runtime_checkable
class Interpolator(Protocol):
    """An interpolation rule over a fixed set of source particles.

    The built-in rules subclass it and inherit the defaults below; any object with these
    members serves :func:`sphpetsc.discretisation.stencil.assemble_rows` as well.

    Attributes
    ----------
    name : str
        The rule's name (one of :data:`sphpetsc.fit.interpolation.INTERPOLATIONS`).
    search_seconds : float
        Time spent in neighbour queries inside the stencil stage (a profile's split).
    shared_rows : bool
        Every query of one centre gets the same neighbour list (one fit per particle):
        the stencil then sums a row's nodes before it builds the row.
    assemble_chunk : RowKernel or None
        Builds whole rows itself (the compiled per-node rule), or None.
    row_sums : RowSums or None
        Sums a row's nodes itself, one functional per row (the 3D per-particle fits), or
        None.
    """

    name: str
    search_seconds: float = 0.0
    shared_rows: bool = False
    assemble_chunk: RowKernel | None = None
    row_sums: RowSums | None = None

    def __call__(self, q: np.ndarray) -> Interpolation:
        """The interpolation at query points ``q`` (Q, d)."""
        ...

    def around(self, centres: np.ndarray, q: np.ndarray, valid: np.ndarray | None = None
               ) -> Interpolation:
        """The interpolation of ``q[valid]`` (row-major) for queries ``q`` (M, P, d)
        grouped around ``centres`` (M, d): a rule may share work within a group (one
        search, one fit). By default every valid query on its own."""
        centres, q, valid = grouped_queries(centres, q, valid)
        return self(q[valid])


def grouped_queries(centres: np.ndarray, q: np.ndarray, valid: np.ndarray | None):
    """The arguments of an ``around(centres, q, valid)`` call in one form: centres (M, d),
    q (M, P, d) and valid (M, P) (all True if omitted), C-contiguous float64 / bool; d is
    the centres' last axis."""
    centres = np.ascontiguousarray(centres, dtype=np.float64)
    d = centres.shape[-1]
    centres = centres.reshape(-1, d)
    q = np.ascontiguousarray(q, dtype=np.float64).reshape(len(centres), -1, d)
    valid = (np.ones(q.shape[:2], dtype=bool) if valid is None
             else np.ascontiguousarray(valid, dtype=bool).reshape(q.shape[:2]))
    return centres, q, valid


def check_fit_arguments(name: str, degree, k, n: int, degrees, dim: int = 2) -> None:
    """Refuse a least-squares rule's degree (one of ``degrees``), neighbours ``k`` (an
    integer ≥ the number of monomials) or ``n`` < k source particles, in one line each."""
    if isinstance(degree, bool) or not isinstance(degree, (int, np.integer)) \
            or degree not in degrees:
        raise ValueError(f"{name} degree must be one of {list(degrees)}, got {degree!r}")
    nm = n_monomials(int(degree), dim)
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < nm:
        raise ValueError(
            f"{name} neighbours must be an integer ≥ {nm} (the number of monomials of "
            f"degree {degree}); got {k!r}. Typical: 12 for degree 2, 20 for degree 3, "
            "30 for degree 5, 50 for degree 7")
    if n < k:
        raise ValueError(f"{name} interpolation needs at least {k} particles, got {n}")
