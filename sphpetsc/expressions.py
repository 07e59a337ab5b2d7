"""Problems from strings: ``--exact "log(sqrt(x**2+y**2)) + x*y**2"``, ``--f … --g …``.

sympy's ``sympify``/``parse_expr`` call Python's ``eval``, so no user string reaches them.
A string is parsed with :mod:`ast` (which executes nothing), every node is checked against
a whitelist (numbers, the names ``x``, ``y``, ``pi``, ``e``, the operators ``+ - * / **``,
unary ``-``/``+``, and calls of the functions in :data:`FUNCTIONS`), and the sympy
expression is built from the tree here. f = Δu is then computed symbolically and every
expression is turned into a numpy function with ``lambdify``.
"""

from __future__ import annotations

import ast
from typing import Callable

import numpy as np

from .problems import Problem

__all__ = ["FUNCTIONS", "parse_expression", "problem_from_strings"]

#: Allowed functions: name → (sympy attribute, number of arguments).
FUNCTIONS: dict[str, tuple[str, int]] = {
    "sin": ("sin", 1), "cos": ("cos", 1), "tan": ("tan", 1),
    "asin": ("asin", 1), "acos": ("acos", 1), "atan": ("atan", 1), "atan2": ("atan2", 2),
    "arcsin": ("asin", 1), "arccos": ("acos", 1), "arctan": ("atan", 1),
    "arctan2": ("atan2", 2),
    "sinh": ("sinh", 1), "cosh": ("cosh", 1), "tanh": ("tanh", 1),
    "asinh": ("asinh", 1), "acosh": ("acosh", 1), "atanh": ("atanh", 1),
    "exp": ("exp", 1), "log": ("log", 1), "ln": ("log", 1), "sqrt": ("sqrt", 1),
    "abs": ("Abs", 1), "cbrt": ("cbrt", 1),
}
_NAMES = ("x", "y", "pi", "e")
_MAX_LENGTH = 2000
_MAX_NODES = 500
_MAX_INT = 10**6  # larger integer literals become floats (no huge exact arithmetic)

Field = Callable[[np.ndarray, np.ndarray], np.ndarray]


def _error(text: str, what: str, why: str) -> ValueError:
    shown = text if len(text) <= 60 else text[:57] + "..."
    return ValueError(f"{what} expression {shown!r}: {why}")


def parse_expression(text: str, what: str = "the"):
    """The sympy expression of ``text``, after checking it against the whitelist.

    Parameters
    ----------
    text : str
        An expression in ``x`` and ``y``, e.g. ``"exp(x)*sin(y)"``.
    what : str
        Which option it came from (``exact``, ``f``, ``g``), for the error message.

    Returns
    -------
    sympy.Expr

    Raises
    ------
    ValueError
        One line naming the expression and the first thing not allowed in it. Nothing of
        the string is executed.
    """
    import sympy

    if not isinstance(text, str):
        raise ValueError(f"{what} expression must be a string, got {type(text).__name__}")
    if not text.strip():
        raise _error(text, what, "empty")
    if len(text) > _MAX_LENGTH:
        raise _error(text, what, f"longer than {_MAX_LENGTH} characters")
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except SyntaxError as exc:
        raise _error(text, what, f"not a valid expression ({exc.msg} at column "
                                 f"{exc.offset})") from None
    if sum(1 for _ in ast.walk(tree)) > _MAX_NODES:
        raise _error(text, what, f"more than {_MAX_NODES} terms")
    x, y = sympy.symbols("x y", real=True)
    names = {"x": x, "y": y, "pi": sympy.pi, "e": sympy.E}
    binops = {ast.Add: lambda a, b: a + b, ast.Sub: lambda a, b: a - b,
              ast.Mult: lambda a, b: a * b, ast.Div: lambda a, b: a / b, ast.Pow: _power}
    allowed_funcs = ", ".join(sorted(FUNCTIONS))

    def build(node):
        if isinstance(node, ast.Constant):
            v = node.value
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise _error(text, what, f"the constant {v!r} is not a number")
            if isinstance(v, int) and abs(v) <= _MAX_INT:
                return sympy.Integer(v)
            if not np.isfinite(float(v)):
                raise _error(text, what, f"the number {v!r} is not finite")
            return sympy.Float(float(v))
        if isinstance(node, ast.Name):
            if node.id not in names:
                raise _error(text, what, f"the name {node.id!r} is not allowed (use x, y, pi, "
                                         f"e and the functions {allowed_funcs})")
            return names[node.id]
        if isinstance(node, ast.BinOp) and type(node.op) in binops:
            return binops[type(node.op)](build(node.left), build(node.right))
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
            val = build(node.operand)
            return -val if isinstance(node.op, ast.USub) else val
        if isinstance(node, ast.Call):
            if not isinstance(node.func, ast.Name) or node.func.id not in FUNCTIONS:
                name = (repr(node.func.id) if isinstance(node.func, ast.Name)
                        else repr(ast.unparse(node.func)))
                raise _error(text, what, f"{name} is not an allowed function (allowed: "
                                         f"{allowed_funcs})")
            attr, nargs = FUNCTIONS[node.func.id]
            if node.keywords or len(node.args) != nargs or any(
                    isinstance(a, ast.Starred) for a in node.args):
                raise _error(text, what, f"{node.func.id} takes {nargs} plain argument(s)")
            return getattr(sympy, attr)(*[build(a) for a in node.args])
        if isinstance(node, ast.BinOp):
            op = {ast.FloorDiv: "//", ast.Mod: "%", ast.MatMult: "@", ast.BitXor: "^ (use **)",
                  ast.BitAnd: "&", ast.BitOr: "|", ast.LShift: "<<", ast.RShift: ">>"}
            raise _error(text, what, f"the operator {op.get(type(node.op), '?')} is not "
                                     "allowed (use + - * / **)")
        kind = {ast.Attribute: "attribute access", ast.Lambda: "a lambda",
                ast.Subscript: "indexing", ast.Compare: "a comparison",
                ast.BoolOp: "and/or", ast.IfExp: "if/else", ast.ListComp: "a comprehension",
                ast.GeneratorExp: "a comprehension", ast.SetComp: "a comprehension",
                ast.DictComp: "a comprehension", ast.NamedExpr: "an assignment",
                ast.JoinedStr: "a string", ast.Tuple: "a tuple", ast.List: "a list"}
        raise _error(text, what, f"{kind.get(type(node), type(node).__name__)} is not allowed")

    try:
        expr = build(tree.body)
    except ValueError:
        raise
    except (ArithmeticError, TypeError, RecursionError) as exc:
        raise _error(text, what, f"cannot be evaluated ({exc or type(exc).__name__})"
                     ) from None
    if expr.has(sympy.zoo, sympy.nan, sympy.oo, -sympy.oo):
        raise _error(text, what, "is infinite or undefined (a division by zero?)")
    return expr


def _power(a, b):
    """a ** b, with number ** number done in floating point (no huge exact integers)."""
    import sympy

    if a.is_Number and b.is_Number:
        try:
            return sympy.Float(float(a) ** float(b))
        except (OverflowError, ZeroDivisionError, TypeError):
            raise ArithmeticError(f"the constant power {a}**{b} overflows") from None
    return a**b


def _numeric(expr, text: str, what: str) -> Field:
    """A numpy function of (x, y) for ``expr``; constants broadcast to the input's shape."""
    import sympy

    x, y = sympy.symbols("x y", real=True)
    try:
        raw = sympy.lambdify((x, y), expr, modules="numpy")
    except Exception as exc:  # sympy's printers raise assorted types
        raise _error(text, what, f"cannot be turned into a numpy function ({exc})") from None

    def fun(xv, yv):
        xv, yv = np.asarray(xv, dtype=float), np.asarray(yv, dtype=float)
        with np.errstate(all="ignore"):  # non-finite values are reported by Problem
            val = np.asarray(raw(xv, yv), dtype=float)
        return np.array(np.broadcast_to(val, np.broadcast_shapes(xv.shape, yv.shape)))

    try:
        fun(np.array([0.31, 0.72]), np.array([0.53, 0.27]))
    except Exception as exc:
        raise _error(text, what, f"cannot be evaluated with numpy ({type(exc).__name__}: "
                                 f"{exc})") from None
    fun.__doc__ = f"{what}(x, y) = {expr}"
    fun.expression = expr
    return fun


def problem_from_strings(exact: str | None = None, f: str | None = None,
                         g: str | None = None) -> Problem:
    """A Poisson problem Δu = f, u = g on ∂D from expression strings.

    Parameters
    ----------
    exact : str, optional
        The solution u(x, y). Alone it defines the problem: f = Δu (symbolically), g = u.
    f, g : str, optional
        The right-hand side and the boundary values, given directly (``exact`` is then
        optional and used for the error norms). A missing one is taken from ``exact``.

    Returns
    -------
    Problem

    Raises
    ------
    ValueError
        One line, for a bad or disallowed expression or a missing piece.

    Examples
    --------
    >>> p = problem_from_strings(exact="x**2 + y**2")
    >>> float(p.rhs(np.array([[0.3, 0.4]]))[0])
    4.0
    """
    if exact is None and (f is None or g is None):
        raise ValueError("a problem needs --exact EXPR, or both --f EXPR and --g EXPR "
                         f"(got exact={exact!r}, f={f!r}, g={g!r})")
    import sympy

    u_expr = parse_expression(exact, "exact") if exact is not None else None
    if f is not None:
        f_expr = parse_expression(f, "f")
    else:
        x, y = sympy.symbols("x y", real=True)
        f_expr = sympy.diff(u_expr, x, 2) + sympy.diff(u_expr, y, 2)
    g_expr = parse_expression(g, "g") if g is not None else u_expr
    f_fun = _numeric(f_expr, exact if f is None else f, "f" if f is not None else "Δ(exact)")
    g_fun = _numeric(g_expr, g if g is not None else exact, "g" if g is not None else "exact")
    u_fun = _numeric(u_expr, exact, "exact") if u_expr is not None else None
    name = exact if exact is not None and f is None and g is None else ", ".join(
        f"{k}={v}" for k, v in (("exact", exact), ("f", f), ("g", g)) if v is not None)
    return Problem(f=f_fun, g=g_fun, exact=u_fun, name=name)
