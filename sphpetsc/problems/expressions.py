"""Problems from strings: ``--exact "log(sqrt(x**2+y**2)) + x*y**2"``, ``--f … --g …``.

The strings are parsed without executing anything and the missing data derived
symbolically by :mod:`.symbolic`; :func:`problem_from_strings` makes the
:class:`~sphpetsc.problems.problem.Problem`.
"""

from __future__ import annotations

from sphpetsc.problems.conditions import Neumann, Robin, parse_bc, parse_condition
from sphpetsc.problems.problem import Problem
from sphpetsc.problems.symbolic import FUNCTIONS, complete_problem, parse_expression

# the parser's names are here too, where callers found them before .symbolic held them
__all__ = ["FUNCTIONS", "complete_problem", "parse_expression", "problem_from_strings"]


def problem_from_strings(exact: str | None = None, f: str | None = None,
                         g: str | None = None, k: str | None = None, c: str | None = None,
                         bc=None, gn: str | None = None) -> Problem:
    """A problem ∇·(k∇u) − c u = f with conditions on ∂D from expression strings.

    Parameters
    ----------
    exact : str, optional
        The solution u(x, y). Alone it defines the problem: f = ∇·(k∇u) − c u (Δu by
        default), g = u, g_N and g_R from u, all symbolically.
    f, g : str, optional
        The right-hand side and the boundary values, given directly (``exact`` is then
        optional and used for the error norms). A missing one is taken from ``exact``.
    k, c : str, optional
        The coefficients (default 1 and 0).
    bc : mapping or sequence, optional
        Tag → condition (see :class:`~sphpetsc.problems.problem.Problem`), or ``--bc`` specs
        ``TAG:KIND`` (:func:`~sphpetsc.problems.problem.parse_bc`).
    gn : str, optional
        An expression in x, y, nx, ny: the data g_N or g_R of every Neumann or Robin
        condition that has none (the ``--gn`` of the command line).

    Returns
    -------
    Problem

    Raises
    ------
    ValueError
        One line, for a bad or disallowed expression or a missing piece.

    Examples
    --------
    >>> import numpy as np
    >>> p = problem_from_strings(exact="x**2 + y**2")
    >>> float(p.rhs(np.array([[0.3, 0.4]]))[0])
    4.0
    """
    if exact is None and (f is None or g is None):
        raise ValueError("a problem needs --exact EXPR, or both --f EXPR and --g EXPR "
                         f"(got exact={exact!r}, f={f!r}, g={g!r})")
    if bc is None:
        bc = {}
    elif not isinstance(bc, dict):
        bc = dict(parse_bc(s) for s in bc)
    bc = {t: parse_condition(v) for t, v in bc.items()}
    if gn is not None:  # --gn: the data of every flux condition given without its own
        bc = {t: (Neumann(gn) if isinstance(cc, Neumann) and cc.gn is None else
                  Robin(cc.alpha, gn) if isinstance(cc, Robin) and cc.gr is None else cc)
              for t, cc in bc.items()}
    name = exact if exact is not None and f is None and g is None else ", ".join(
        f"{kk}={v}" for kk, v in (("exact", exact), ("f", f), ("g", g)) if v is not None)
    return Problem(f=f, g=g, exact=exact, name=name, k=k, c=c, bc=bc)
