"""Error measures of METHOD.md, serial or over the ranks of a communicator.

Every rank passes its own interior values; with ``comm`` the maxima and sums are reduced
over the ranks, so every rank gets the same global number (collective).
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["delta", "l2_error"]


def _max(comm: Any, v: float) -> float:
    # one float per rank: gathering them all costs what a MAX reduction costs and needs
    # no mpi4py here (the numerical core does not import it)
    return v if comm is None else float(np.max(comm.allgather(v)))  # NaN propagates


def _sum(comm: Any, v: float) -> float:
    return v if comm is None else float(comm.allreduce(v))  # the default op is a sum


def delta(u: np.ndarray, exact: np.ndarray, comm: Any = None) -> float:
    """δ = max_i |u_exact(x_i) − u_i| / max_i |u_exact(x_i)| over interior particles.

    Parameters
    ----------
    u, exact : ndarray
        Computed and exact values at (this rank's) interior particles; may be empty on a rank.
    comm : mpi4py communicator, optional
        Reduce over its ranks (collective); ``None``: the arrays are the whole set.

    Examples
    --------
    >>> delta(np.array([1.0, 2.1]), np.array([1.0, 2.0]))
    0.050000000000000044
    """
    u, exact = np.asarray(u, dtype=float), np.asarray(exact, dtype=float)
    scale = _max(comm, float(np.max(np.abs(exact))) if exact.size else 0.0)
    err = _max(comm, float(np.max(np.abs(exact - u))) if exact.size else 0.0)
    return err / scale if scale > 0 else err


def l2_error(u: np.ndarray, exact: np.ndarray, area: float = 1.0, comm: Any = None) -> float:
    """Discrete L2 error sqrt(|D|/N · Σ_i (u_i − u_exact(x_i))²), approximating ‖u − u_h‖_L2(D).

    N is the number of interior particles over all ranks of ``comm`` (collective), or of the
    arrays given when ``comm`` is None.
    """
    e = np.asarray(u, dtype=float) - np.asarray(exact, dtype=float)
    n = _sum(comm, float(e.size))
    sq = _sum(comm, float(np.sum(e**2)))
    return float(np.sqrt(area * sq / n)) if n else 0.0
