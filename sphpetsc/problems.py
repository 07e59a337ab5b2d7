"""Poisson problems Δu = f in D, u = g on ∂D: the paper's u1–u4 and user problems."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

__all__ = ["PAPER_SOLUTIONS", "Problem", "get_problem"]

Field = Callable[[np.ndarray, np.ndarray], np.ndarray]


@dataclass(frozen=True)
class Problem:
    """Dirichlet problem Δu = f in D, u = g on ∂D.

    Parameters
    ----------
    f : callable
        Right-hand side f(x, y) (vectorised over arrays).
    g : callable
        Boundary values g(x, y).
    exact : callable, optional
        The exact solution, if known (used for errors and ``u_exact`` output).
    name : str
        A label for summaries.
    """

    f: Field
    g: Field
    exact: Field | None = None
    name: str = "user"

    @classmethod
    def from_solution(cls, u: Field, laplacian: Field, name: str = "user") -> Problem:
        """A manufactured problem: f = Δu, g = u, exact = u."""
        return cls(f=laplacian, g=u, exact=u, name=name)

    def rhs(self, points: np.ndarray) -> np.ndarray:
        return _evaluate(self.f, points, "f")

    def boundary_values(self, points: np.ndarray) -> np.ndarray:
        return _evaluate(self.g, points, "g")

    def exact_values(self, points: np.ndarray) -> np.ndarray | None:
        return None if self.exact is None else _evaluate(self.exact, points, "exact")


def _evaluate(fun: Field, points: np.ndarray, what: str) -> np.ndarray:
    x, y = points[:, 0], points[:, 1]
    val = np.broadcast_to(np.asarray(fun(x, y), dtype=float), x.shape)
    if not np.all(np.isfinite(val)):
        bad = points[~np.isfinite(val)][0]
        raise ValueError(f"problem function {what}(x, y) is not finite at ({bad[0]:g}, {bad[1]:g})")
    return np.array(val)


def _u1(x, y):
    return x + y


def _lap_u1(x, y):
    return np.zeros_like(x)


def _u2(x, y):
    return x**2 * (1 - x) ** 2 + y**2 * (1 - y) ** 2


def _lap_u2(x, y):
    return 2 - 12 * x + 12 * x**2 + 2 - 12 * y + 12 * y**2


def _u3(x, y):
    return np.sin(2 * np.pi * x) * np.sin(2 * np.pi * y)


def _lap_u3(x, y):
    return -8 * np.pi**2 * np.sin(2 * np.pi * x) * np.sin(2 * np.pi * y)


def _u4(x, y):
    return np.exp(np.cos(x + y + 5))


def _lap_u4(x, y):
    s = x + y + 5
    return 2 * np.exp(np.cos(s)) * (np.sin(s) ** 2 - np.cos(s))


#: The test solutions of the paper (METHOD.md, "The paper's experiment").
PAPER_SOLUTIONS: dict[str, Problem] = {
    "u1": Problem.from_solution(_u1, _lap_u1, "u1"),
    "u2": Problem.from_solution(_u2, _lap_u2, "u2"),
    "u3": Problem.from_solution(_u3, _lap_u3, "u3"),
    "u4": Problem.from_solution(_u4, _lap_u4, "u4"),
}


def get_problem(name: str) -> Problem:
    """One of the paper's problems by name (``u1`` … ``u4``)."""
    try:
        return PAPER_SOLUTIONS[name]
    except KeyError:
        raise ValueError(
            f"solution must be one of {sorted(PAPER_SOLUTIONS)}, got {name!r}"
        ) from None
