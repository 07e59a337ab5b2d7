"""Widening: a fit whose k nearest do not determine its polynomial is refitted to more.

k points on ``degree`` lines do not determine a polynomial of that degree (a quintic on
5 grid rows), which happens next to a straight boundary on a grid, where the k nearest of
a quadrature point fill a half disk. Such a query is fitted again to its ⌈1.5 k'⌉ nearest
(k' = k, then the last count) until the fit is determined (:func:`widened`); its reach is
then the distance of the last neighbour used. The decision depends only on the k'
nearest, so the answer is still independent of the particles beyond the reach. Results
of different widths are padded to the widest (the nearest neighbour's index, coefficient
0: :func:`widen_rows`). Used by the numpy and the compiled rules alike.

A fit that is determined but unstable, its Lebesgue constant Σ_m |c_m| at the query above
the scheme's bound, is refitted the same way, at most
:data:`~sphpetsc.fit.constants.LEBESGUE_ROUNDS` times, and the last fit kept
(:func:`refit_needed`, the one rule of the per-node and the per-particle fits, numpy and
compiled). A fit's state is a code: :data:`FINE`, :data:`NOT_DETERMINED`,
:data:`UNCOVERED` (a per-particle fit's disk misses a query), :data:`UNSTABLE`.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from sphpetsc.fit.constants import LEBESGUE_ROUNDS

__all__ = ["FINE", "NOT_DETERMINED", "UNCOVERED", "UNSTABLE", "lebesgue_codes",
           "not_determined", "pad", "refit_needed", "widen_rows", "widened", "wider"]

#: A fit's codes (int8): fine; its neighbours do not determine it (rank deficient V, or a
#: coefficient sum above :data:`~sphpetsc.fit.constants.LIMIT`); its disk does not cover
#: its queries (per particle); its Lebesgue constant is above the scheme's bound.
FINE, NOT_DETERMINED, UNCOVERED, UNSTABLE = 0, 1, 2, 3


def refit_needed(code, rounds):
    """Whether a fit of state ``code`` after ``rounds`` refits is refitted to more
    neighbours: not determined always, unstable for the first
    :data:`~sphpetsc.fit.constants.LEBESGUE_ROUNDS` refits (then it is kept). Element-wise
    on arrays; the compiled kernels run the same function (scalars).

    Examples
    --------
    >>> refit_needed(np.array([0, 1, 3, 3]), np.array([0, 9, 0, 3])).tolist()
    [False, True, True, False]
    """
    return (code == NOT_DETERMINED) | ((code == UNSTABLE) & (rounds < LEBESGUE_ROUNDS))


def lebesgue_codes(bad: np.ndarray, coef: np.ndarray, bound: float) -> np.ndarray:
    """Codes (int8) of per-node fits: :data:`NOT_DETERMINED` where ``bad``, else
    :data:`UNSTABLE` where Σ_m |c_m| (the Lebesgue constant at the query) exceeds
    ``bound``, else :data:`FINE` (the compiled kernels' test, in numpy)."""
    over = np.abs(coef).sum(axis=1) > bound
    return np.where(bad, NOT_DETERMINED, np.where(over, UNSTABLE, FINE)).astype(np.int8)


def wider(k: int, n: int) -> int:
    """The next neighbour count of a refit: ⌈1.5 k⌉, at most ``n``."""
    return min(n, -(-3 * k // 2))


def not_determined(name: str, k: int, degree: int, b: np.ndarray) -> ValueError:
    """The one-line error of a fit whose neighbours do not determine its polynomial."""
    return ValueError(
        f"{name} interpolation: the {k} particles nearest to ({b[0]:.6g}, {b[1]:.6g}) do "
        f"not determine a degree-{degree} polynomial (nearly collinear); use more "
        "neighbours or a lower degree"
    )


def pad(idx: np.ndarray, coef: np.ndarray, width: int):
    """(indices, coefficients) padded to ``width`` columns with the nearest neighbour's
    index and coefficient 0.

    Examples
    --------
    >>> i, c = pad(np.array([[4, 2]]), np.array([[0.7, 0.3]]), 3)
    >>> i.tolist(), c.tolist()
    ([[4, 2, 4]], [[0.7, 0.3, 0.0]])
    """
    grow = width - idx.shape[1]
    if grow <= 0:
        return idx, coef
    return (np.concatenate([idx, np.repeat(idx[:, :1], grow, axis=1)], axis=1),
            np.concatenate([coef, np.zeros((len(coef), grow))], axis=1))


def widen_rows(idx, coef, reach, pos, w_idx, w_coef, w_reach):
    """Rows ``pos`` of a result replaced by wider fits, everything padded to the widest."""
    width = max(idx.shape[1], w_idx.shape[1])
    idx, coef = pad(idx, coef, width)
    w_idx, w_coef = pad(w_idx, w_coef, width)
    idx[pos] = w_idx
    coef[pos] = w_coef
    reach[pos] = w_reach
    return idx, coef, reach


def widened(fit: Callable, q: np.ndarray, k: int, n: int, name: str, degree: int):
    """Fits of the queries ``q`` whose k nearest did not determine the polynomial, or gave
    it a Lebesgue constant above the bound, to ever more neighbours (module docstring).

    ``fit(k, q)`` returns (indices (Q, k), coefficients (Q, k), reach (Q,), codes (Q,))
    for the k nearest of each query, the codes of :func:`lebesgue_codes`; ``n`` is the
    number of source particles. Returns (indices, coefficients, reach), padded to the
    widest; a query not determined by all n particles is a ``ValueError``.
    """
    out = None
    todo = np.arange(len(q))
    rounds = 0
    while len(todo):
        k = wider(k, n)
        rounds += 1
        idx, coef, reach, code = fit(k, q[todo])
        bad = code == NOT_DETERMINED
        if bad.any() and k == n:
            raise not_determined(name, k, degree, q[todo[np.argmax(bad)]])
        again = refit_needed(code, rounds) & (k < n)
        done = ~again
        if out is None:  # the first round: every query, the bad ones redone below
            out = (idx, coef, reach)
        else:
            out = widen_rows(*out, todo[done], idx[done], coef[done], reach[done])
        todo = todo[again]
    return out
