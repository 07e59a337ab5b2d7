"""The quality of a rank's rows: exactly singular rows, poor rows (a diagonal that is not
positive, or an off-diagonal weight above :data:`POOR_ROW_RATIO` times it) and the
condition of a small system.

These read the rows alone (not the particles), so their answer is the same on any
number of ranks; the blocks bound their temporaries (a few MB, not bytes per nonzero).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from sphpetsc.discretisation.schemes import Scheme
from sphpetsc.exceptions import SolverError

if TYPE_CHECKING:  # the rows' container; stencil imports this module
    from sphpetsc.discretisation.stencil import LocalRows

__all__ = ["POOR_ROW_RATIO", "SMALL_SYSTEM", "check_singular_rows", "check_small_system",
           "row_quality"]


def check_singular_rows(rows: LocalRows, disc: Any, comm: Any = None) -> None:
    """Refuse an exactly singular matrix: rows whose entries all (nearly) cancel.

    The paper's rule does this near ∂D on scattered nodes: with h_i shrunk, every
    quadrature point of particle i has the same three nearest particles, i itself among
    them, and the symmetric rule sums the linear interpolant's increments to zero.
    ``disc`` is the scheme (or a baseline) that made the rows; with ``comm`` the count is
    summed over its ranks (collective), so every rank raises alike.

    Raises
    ------
    sphpetsc.exceptions.SolverError
        ``reason='SINGULAR_MATRIX'``, naming how many rows vanish.
    """
    # Σ_m |A_im| per row, a block of rows at a time (no array of the rows' size)
    absrow = _row_abs_sums(rows)
    # a scheme's rows are scaled to a unit weight sum: each row is its own yardstick (a
    # rank with one row must be judged too); a baseline's against a typical row
    if isinstance(disc, Scheme):
        ref = 1.0
    else:
        ref = float(np.median(absrow)) if len(absrow) else 0.0
    nzero = int(np.count_nonzero(absrow <= 1e-10 * ref))
    nzero = nzero if comm is None else comm.allreduce(nzero)
    if nzero:
        hint = ""
        if isinstance(disc, Scheme) and disc.interpolation == "nearest3":
            hint = ("; the three-nearest rule (scheme 'paper') does this near ∂D on "
                    "scattered particles: use scheme 'robust' or 'lsq', or layout 'grid'")
        raise SolverError(f"singular matrix: {nzero} row(s) of −Δ_h vanish{hint}",
                          reason="SINGULAR_MATRIX")


#: A row is *poor* when its diagonal is not positive or its off-diagonal weight
#: Σ_{m≠i} |a_im| exceeds this multiple of a_ii: on Halton, grid, jitter and SPH-like
#: particles every row of every preset stays below 9
#: (docs/results/particle_sets/particle_sets.md), while the
#: rows of a fit with too few neighbours on uniform random particles reach 10³–10⁴.
POOR_ROW_RATIO = 10.0


#: Rows per block of :func:`row_quality` and :func:`_row_abs_sums`.
_QUALITY_BLOCK = 1 << 16


def _blocks(rows: LocalRows):
    """The rows a block at a time: (lo, hi, the block's entries a:b, each entry's row in
    the block) — temporaries of a block's size, not of the rows'."""
    m = len(rows.indptr) - 1
    for lo in range(0, m, _QUALITY_BLOCK):
        hi = min(m, lo + _QUALITY_BLOCK)
        a, b = int(rows.indptr[lo]), int(rows.indptr[hi])
        yield lo, hi, a, b, np.repeat(np.arange(hi - lo), np.diff(rows.indptr[lo:hi + 1]))


def _row_abs_sums(rows: LocalRows) -> np.ndarray:
    """Σ_m |A_im| of every row, a block of rows at a time."""
    out = np.zeros(len(rows.indptr) - 1)
    for lo, hi, a, b, owner in _blocks(rows):
        out[lo:hi] = np.bincount(owner, weights=np.abs(rows.data[a:b]), minlength=hi - lo)
    return out


def row_quality(rows: LocalRows) -> tuple[np.ndarray, np.ndarray]:
    """The diagonal a_ii of each row and its off-diagonal ratio Σ_{m≠i} |a_im| / a_ii
    (``inf`` where a_ii ≤ 0): what a failed solve reports about the rows it was given.

    Examples
    --------
    >>> from sphpetsc.discretisation.stencil import LocalRows
    >>> r = LocalRows(np.array([0, 1]), np.array([0, 2, 4]), np.array([0, 1, 0, 1]),
    ...               np.array([1.0, -0.5, 2.0, -0.1]), np.zeros(2), np.ones(2),
    ...               np.zeros(2), np.ones(2))
    >>> diag, ratio = row_quality(r)
    >>> diag.tolist(), ratio.tolist()
    ([1.0, -0.1], [0.5, inf])
    """
    m = len(rows.indptr) - 1
    absrow, diag = np.zeros(m), np.zeros(m)
    # a block of rows at a time: the temporaries (owner, |a|, the diagonal mask) stay
    # small instead of ~25 B per nonzero (the stencil stage's peak at 10^6 particles)
    for lo, hi, a, b, owner in _blocks(rows):
        data = rows.data[a:b]
        absrow[lo:hi] = np.bincount(owner, weights=np.abs(data), minlength=hi - lo)
        on_diag = rows.indices[a:b] == rows.rows[lo:hi][owner]
        diag[lo:hi] = np.bincount(owner[on_diag], weights=data[on_diag], minlength=hi - lo)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(diag > 0, (absrow - np.abs(diag)) / diag, np.inf)
    return diag, ratio


#: Systems up to this many unknowns get a dense rank check (a few ms): with very few
#: particles a rule can give rows that do not vanish but depend on each other.
SMALL_SYSTEM = 1000
#: unit-scaled rows: a larger condition number is refused as singular. 1e8, not 1e13: the
#: property tests' clustered particles gave small systems of condition 6.8e9 and 4.5e11 whose
#: LU solution missed x + y by up to 7.8e-7 (cond · 1e-16 is the error an answer carries)
_SINGULAR_COND = 1e8


def check_small_system(dense: np.ndarray, disc: Any) -> float:
    """Refuse a small matrix that is singular although no row vanishes.

    With a handful of particles the three-nearest rule can make two rows multiples of
    each other (a property test's 3 particles). Called on systems of at most
    :data:`SMALL_SYSTEM` unknowns, as a dense array (the whole matrix, on one rank).

    Returns
    -------
    float
        The condition number (2-norm; 1.0 for an empty matrix).

    Raises
    ------
    sphpetsc.exceptions.SolverError
        ``reason='SINGULAR_MATRIX'`` when the condition number exceeds 1e8.
    """
    if dense.size == 0:
        return 1.0
    sv = np.linalg.svd(dense, compute_uv=False)
    cond = float(sv[0] / sv[-1]) if sv[-1] > 0 else float("inf")
    if not cond <= _SINGULAR_COND:
        hint = ""
        if isinstance(disc, Scheme) and disc.interpolation == "nearest3":
            hint = ": the three-nearest rule (scheme 'paper') does not determine u here"
        raise SolverError(f"singular matrix: {dense.shape[0]} unknowns, condition number "
                          f"{cond:.1e}{hint}; use more particles, or scheme 'lsq'",
                          reason="SINGULAR_MATRIX")
    return cond
