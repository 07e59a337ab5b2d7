"""Exact solutions in three dimensions: the 3D analogues of the paper's u1–u4.

Each 2D solution is carried to 3D by giving z the role x and y have, so that it keeps
what it tests:

``u1 = x + y + z``
    linear: every consistent scheme reproduces it to rounding (the 2D u1's role).
``u2 = x²(1−x)² + y²(1−y)² + z²(1−z)²``
    a quartic sum, zero at the unit cube's corners; a degree-5 fit is exact on it, a cubic
    one is not.
``u3 = sin 2πx sin 2πy sin 2πz``
    one period per unit in each direction, u = 0 on the unit cube's faces, Δu = −12π² u:
    the oscillating, hardest case, as the 2D u3 (Δu = −8π² u).
``u4 = exp(cos(x + y + z + 5))``
    the 2D u4 along the diagonal x + y + z: smooth, not separable, no symmetry of the cube.
``p3 = eˣ sin y cos z + xyz``
    the issue's prototype solution (Δu = −eˣ sin y cos z), for its documented numbers.

Each is a plain :class:`~sphpetsc.problems.problem.Problem` (which evaluates its functions
of every coordinate column, f(x, y, z) for points (n, 3)), with ∇u as a 3-vector
(``exact_gradient``, for Neumann and Robin data).
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from sphpetsc.problems.problem import Problem

__all__ = ["SOLUTIONS3D", "get_problem3d"]

Field3 = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]


def _manufactured(u: Field3, laplacian: Field3, gradient: Callable, name: str) -> Problem:
    """f = Δu, g = u, exact = u, ∇u from ``gradient(points (m, 3)) → (m, 3)``."""
    return Problem(f=laplacian, g=u, exact=u, name=name, exact_gradient=gradient)


def _cols(points: np.ndarray):
    p = np.asarray(points, dtype=float).reshape(-1, 3)
    return p[:, 0], p[:, 1], p[:, 2]


def _u1(x, y, z):
    return x + y + z


def _lap_u1(x, y, z):
    return np.zeros_like(x)


def _grad_u1(points):
    return np.ones((len(np.asarray(points).reshape(-1, 3)), 3))


def _u2(x, y, z):
    return x**2 * (1 - x) ** 2 + y**2 * (1 - y) ** 2 + z**2 * (1 - z) ** 2


def _lap_u2(x, y, z):
    return sum(2 - 12 * t + 12 * t**2 for t in (x, y, z))


def _grad_u2(points):
    return np.column_stack([2 * t * (1 - t) * (1 - 2 * t) for t in _cols(points)])


_K = 2 * np.pi


def _u3(x, y, z):
    return np.sin(_K * x) * np.sin(_K * y) * np.sin(_K * z)


def _lap_u3(x, y, z):
    return -3 * _K**2 * _u3(x, y, z)


def _grad_u3(points):
    x, y, z = _cols(points)
    sx, sy, sz = np.sin(_K * x), np.sin(_K * y), np.sin(_K * z)
    cx, cy, cz = np.cos(_K * x), np.cos(_K * y), np.cos(_K * z)
    return _K * np.column_stack([cx * sy * sz, sx * cy * sz, sx * sy * cz])


def _u4(x, y, z):
    return np.exp(np.cos(x + y + z + 5))


def _lap_u4(x, y, z):
    s = x + y + z + 5
    return 3 * np.exp(np.cos(s)) * (np.sin(s) ** 2 - np.cos(s))


def _grad_u4(points):
    x, y, z = _cols(points)
    s = x + y + z + 5
    d = -np.sin(s) * np.exp(np.cos(s))
    return np.column_stack([d, d, d])


def _p3(x, y, z):
    return np.exp(x) * np.sin(y) * np.cos(z) + x * y * z


def _lap_p3(x, y, z):
    return -np.exp(x) * np.sin(y) * np.cos(z)


def _grad_p3(points):
    x, y, z = _cols(points)
    e = np.exp(x)
    return np.column_stack([e * np.sin(y) * np.cos(z) + y * z,
                            e * np.cos(y) * np.cos(z) + x * z,
                            -e * np.sin(y) * np.sin(z) + x * y])


#: The 3D test solutions by name (module docstring).
SOLUTIONS3D: dict[str, Problem] = {
    "u1": _manufactured(_u1, _lap_u1, _grad_u1, "u1"),
    "u2": _manufactured(_u2, _lap_u2, _grad_u2, "u2"),
    "u3": _manufactured(_u3, _lap_u3, _grad_u3, "u3"),
    "u4": _manufactured(_u4, _lap_u4, _grad_u4, "u4"),
    "p3": _manufactured(_p3, _lap_p3, _grad_p3, "p3"),
}


def get_problem3d(name: str) -> Problem:
    """One of :data:`SOLUTIONS3D` by name."""
    try:
        return SOLUTIONS3D[name]
    except KeyError:
        raise ValueError(f"3D solution must be one of {sorted(SOLUTIONS3D)}, got "
                         f"{name!r}") from None
