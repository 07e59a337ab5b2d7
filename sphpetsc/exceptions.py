"""The errors every layer raises: one place, so that the numerical core can raise what the
PETSc layer raises without importing it."""

from __future__ import annotations

__all__ = ["SolverError"]


class SolverError(RuntimeError):
    """The linear system could not be solved; ``reason`` is PETSc's converged reason
    (``DIVERGED_…``) or ``SINGULAR_MATRIX`` (found before the solve).

    A failed Krylov solve also carries ``iterations``, ``residuals`` (the last values of
    the residual history, oldest first), ``trend`` (``growing``, ``stagnating`` or
    ``falling``) and ``hint`` (what to try), all of them in the one-line message too.
    """

    def __init__(self, message: str, reason: str = "DIVERGED", iterations: int | None = None,
                 residuals: tuple[float, ...] = (), trend: str = "", hint: str = ""):
        super().__init__(message)
        self.reason = reason
        self.iterations = iterations
        self.residuals = tuple(residuals)
        self.trend = trend
        self.hint = hint
