"""Boundary conditions on a tagged part of ∂D: :class:`Dirichlet` (u = g), :class:`Neumann`
(k ∂u/∂n = g_N) and :class:`Robin` (k ∂u/∂n + α u = g_R), and their command-line specs
(``--bc TAG:KIND``)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Union

import numpy as np

__all__ = ["KINDS", "BoundaryField", "Condition", "Dirichlet", "Field", "Neumann", "Robin",
           "constant_data", "is_number", "parse_bc", "parse_condition"]

#: Interior data: values at coordinates (x, y) given as arrays.
Field = Callable[[np.ndarray, np.ndarray], np.ndarray]
#: Boundary data of a Neumann or Robin condition: values at points (m, d) with normals (m, d).
BoundaryField = Callable[[np.ndarray, np.ndarray], np.ndarray]

#: The condition kinds, as ``--bc TAG:KIND`` spells them (Robin as ``robin:ALPHA``).
KINDS = ("dirichlet", "neumann", "robin")


@dataclass(frozen=True)
class Dirichlet:
    """u = g on a part of ∂D.

    Parameters
    ----------
    g : callable, str, float or None
        g(x, y), an expression in x and y, or a number. None: the problem's g.
    """

    g: Field | str | float | None = None
    kind = "dirichlet"


@dataclass(frozen=True)
class Neumann:
    """k ∂u/∂n = g_N on a part of ∂D (n the outward unit normal).

    Parameters
    ----------
    gn : callable, str, float or None
        g_N(points, normals) with arrays (m, d) → (m,), an expression in x, y, nx, ny, or
        a number. None: k ∇u·n of the exact solution (which must then be an expression,
        and so must k).
    """

    gn: BoundaryField | str | float | None = None
    kind = "neumann"


@dataclass(frozen=True)
class Robin:
    """k ∂u/∂n + α u = g_R on a part of ∂D, α > 0.

    Parameters
    ----------
    alpha : float
        α, a finite number > 0.
    gr : callable, str, float or None
        g_R(points, normals), an expression in x, y, nx, ny, or a number. None:
        k ∇u·n + α u of the exact solution (an expression, as k).
    """

    alpha: float
    gr: BoundaryField | str | float | None = None
    kind = "robin"

    def __post_init__(self):
        a = self.alpha
        if (isinstance(a, bool) or not isinstance(a, (int, float, np.integer, np.floating))
                or not np.isfinite(a) or a <= 0):
            raise ValueError(f"a Robin condition needs a number alpha > 0, got alpha={a!r}")


Condition = Union[Dirichlet, Neumann, Robin]


def parse_condition(spec: Any) -> Condition:
    """A condition from a kind spec: ``dirichlet``, ``neumann`` or ``robin:ALPHA`` (a
    :class:`Dirichlet`, :class:`Neumann` or :class:`Robin` passes through).

    Raises
    ------
    ValueError
        One line naming the spec and the accepted kinds, or a bad α.
    """
    if isinstance(spec, (Dirichlet, Neumann, Robin)):
        return spec
    accepted = "dirichlet, neumann, robin:ALPHA"
    if not isinstance(spec, str):
        raise ValueError(f"a boundary condition must be Dirichlet(g), Neumann(gn), "
                         f"Robin(alpha, gr) or one of {accepted}, got {spec!r}")
    kind, _, rest = spec.strip().partition(":")
    kind = kind.strip().lower()
    if kind not in KINDS:
        raise ValueError(f"unknown boundary condition kind {kind!r} in {spec!r}; the kinds "
                         f"are {accepted}")
    if kind != "robin":
        if rest:
            raise ValueError(f"boundary condition {spec!r}: {kind} takes no parameter")
        return Dirichlet() if kind == "dirichlet" else Neumann()
    try:
        alpha = float(rest)
    except ValueError:
        raise ValueError(f"boundary condition {spec!r}: robin needs a number alpha > 0, as "
                         "in robin:2") from None
    return Robin(alpha)


def parse_bc(spec: str) -> tuple[str, Condition]:
    """A command-line ``--bc TAG:KIND`` spec, e.g. ``top:robin:2`` → ``("top", Robin(2))``.

    KIND is ``dirichlet``, ``neumann`` or ``robin:ALPHA``; the data (g, g_N, g_R) are
    left to the problem (derived from the exact solution, or ``--gn``).

    Raises
    ------
    ValueError
        One line for a spec without a tag or a kind, an unknown kind, or α ≤ 0.
    """
    if not isinstance(spec, str) or ":" not in spec:
        raise ValueError(f"--bc {spec!r}: expected TAG:KIND, KIND one of dirichlet, neumann, "
                         "robin:ALPHA (e.g. left:neumann, top:robin:2)")
    tag, _, kind = spec.strip().partition(":")
    if not tag.strip():
        raise ValueError(f"--bc {spec!r}: the tag is empty; expected TAG:KIND")
    try:
        return tag.strip(), parse_condition(kind)
    except ValueError as exc:
        raise ValueError(f"--bc {spec!r}: {exc}") from None


def is_number(v) -> bool:
    """True for a real number given as data (not a bool, a string or an array)."""
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool)


def constant_data(value: float) -> BoundaryField:
    """Boundary data that is one number."""
    v = float(value)

    def data(points, normals):
        return np.full(len(points), v)

    data.__doc__ = f"constant {v:g}"
    return data
