"""Expression strings to numpy functions, and the data derived from them symbolically.

sympy's ``sympify``/``parse_expr`` call Python's ``eval``, so no user string reaches them.
A string is parsed with :mod:`ast` (which executes nothing), every node is checked against
a whitelist (numbers, the names ``x``, ``y``, ``pi``, ``e`` (and ``nx``, ``ny``, the outward
normal, in Neumann and Robin data), the operators ``+ - * / **``, unary ``-``/``+``, and
calls of the functions in :data:`FUNCTIONS`), and the sympy expression is built from the
tree here. The derived data are computed symbolically, from the exact solution u and the
coefficients k and c:

* f = ∇·(k ∇u) − c u (Δu when k = 1 and c = 0), with ∇k symbolic;
* g = u; g_N = k ∇u·n; g_R = k ∇u·n + α u;

and every expression is turned into a numpy function with ``lambdify``.

``step(s)`` is 1 where s > 0, 0 where s < 0 and ½ on s = 0 (sympy's Heaviside): a
piecewise-constant k such as ``1 + 9*step(0.25 - x**2 - y**2)`` (an inclusion). Its
derivative, a delta on the jump, is taken as 0 in every derived datum (∇k, f, g_N, ∇u)
of a problem with a step (elsewhere a delta, such as Δ of ``abs(x)``, is refused):
they are the values away from the jump, which is f = ∇·(k∇u) when the exact solution's
flux k ∇u·n is continuous across it (a solution of the interface problem). A k with a
step takes the flux form of the rows (:attr:`~sphpetsc.problems.problem.Problem.k_form`).
"""

from __future__ import annotations

import ast
from typing import Any

import numpy as np

from sphpetsc.problems.conditions import (
    Dirichlet,
    Field,
    Neumann,
    Robin,
    constant_data,
    is_number,
)

__all__ = ["FUNCTIONS", "complete_problem", "has_step", "parse_expression"]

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
    "step": ("Heaviside", 1), "heaviside": ("Heaviside", 1),
}
_NAMES = ("x", "y", "z", "pi", "e")
_MAX_LENGTH = 2000
_MAX_NODES = 500
_MAX_INT = 10**6  # larger integer literals become floats (no huge exact arithmetic)


def _error(text: str, what: str, why: str) -> ValueError:
    shown = text if len(text) <= 60 else text[:57] + "..."
    return ValueError(f"{what} expression {shown!r}: {why}")


def parse_expression(text: str, what: str = "the", normal: bool = False):
    """The sympy expression of ``text``, after checking it against the whitelist.

    Parameters
    ----------
    text : str
        An expression in ``x`` and ``y``, e.g. ``"exp(x)*sin(y)"``.
    what : str
        Which option it came from (``exact``, ``f``, ``g``), for the error message.
    normal : bool
        Allow ``nx`` and ``ny``, the components of the outward normal (boundary data).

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
    x, y, z = sympy.symbols("x y z", real=True)
    names = {"x": x, "y": y, "z": z, "pi": sympy.pi, "e": sympy.E}
    if normal:
        names.update(zip(("nx", "ny", "nz"), sympy.symbols("nx ny nz", real=True)))
    shown_names = "x, y, z, nx, ny, nz, pi, e" if normal else "x, y, z, pi, e"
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
                raise _error(text, what, f"the name {node.id!r} is not allowed (use "
                                         f"{shown_names} and the functions {allowed_funcs})")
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


def _drop_deltas(expr, steps: bool):
    """``expr`` with every DiracDelta replaced by 0 when the data have a step (``steps``:
    the deltas are the step's derivative, module notes); else ``expr`` (a delta from
    ``abs`` stays, and cannot be evaluated: one line)."""
    import sympy

    if not steps or not expr.has(sympy.DiracDelta):
        return expr
    return expr.replace(sympy.DiracDelta, lambda *args: sympy.S.Zero)


def has_step(expr) -> bool:
    """Whether a sympy expression (or None) holds a step (Heaviside): a k that jumps."""
    if expr is None:
        return False
    import sympy

    return bool(getattr(expr, "has", lambda *_: False)(sympy.Heaviside))


def _numeric(expr, text: str, what: str, steps: bool = False) -> Field:
    """A numpy function of the coordinates (x, y) or (x, y, z) for ``expr`` (z is 0 when
    only two are given); constants broadcast to the input's shape."""
    import sympy

    expr = _drop_deltas(expr, steps)
    syms = sympy.symbols("x y z", real=True)
    try:
        raw = sympy.lambdify(syms, expr, modules="numpy")
    except Exception as exc:  # sympy's printers raise assorted types
        raise _error(text, what, f"cannot be turned into a numpy function ({exc})") from None

    def fun(xv, yv, zv=None):
        xv, yv = np.asarray(xv, dtype=float), np.asarray(yv, dtype=float)
        shape = np.broadcast_shapes(xv.shape, yv.shape)
        zv = np.zeros(shape) if zv is None else np.asarray(zv, dtype=float)
        shape = np.broadcast_shapes(shape, zv.shape)
        with np.errstate(all="ignore"):  # non-finite values are reported by Problem
            val = np.asarray(raw(xv, yv, zv), dtype=float)
        return np.array(np.broadcast_to(val, shape))

    return _probed(fun, (np.array([0.31, 0.72]), np.array([0.53, 0.27])), expr, text, what,
                   "x, y, z")


def _columns(a: np.ndarray, d: int = 3) -> list:
    """The first ``d`` columns of (m, d') ``a``, zeros for the missing ones (a 2D point
    has z = 0, a 2D normal n_z = 0)."""
    a = np.asarray(a, dtype=float)
    return [a[:, i] if i < a.shape[1] else np.zeros(len(a)) for i in range(d)]


def _probed(fun, probe: tuple, expr, text: str, what: str, variables: str):
    """``fun`` once evaluated at ``probe`` (one clear error if numpy cannot), with its
    docstring and ``expression`` set."""
    try:
        fun(*probe)
    except Exception as exc:
        raise _error(text, what, f"cannot be evaluated with numpy ({type(exc).__name__}: "
                                 f"{exc})") from None
    fun.__doc__ = f"{what}({variables}) = {expr}"
    fun.expression = expr
    return fun


def _numeric_boundary(expr, text: str, what: str, steps: bool = False):
    """Boundary data ``data(points (m, d), normals (m, d)) → (m,)`` for an expression in
    x, y, z, nx, ny, nz (z and n_z are 0 in 2D)."""
    import sympy

    expr = _drop_deltas(expr, steps)
    syms = sympy.symbols("x y z nx ny nz", real=True)
    try:
        raw = sympy.lambdify(syms, expr, modules="numpy")
    except Exception as exc:  # sympy's printers raise assorted types
        raise _error(text, what, f"cannot be turned into a numpy function ({exc})") from None

    def data(points, normals):
        p, n = np.asarray(points, dtype=float), np.asarray(normals, dtype=float)
        with np.errstate(all="ignore"):
            val = np.asarray(raw(*_columns(p), *_columns(n)), dtype=float)
        return np.array(np.broadcast_to(val, (len(p),)))

    return _probed(data, (np.array([[0.31, 0.53]]), np.array([[0.6, 0.8]])), expr, text,
                   what, "x, y, z, nx, ny, nz")


def _numeric_gradient(expr, text: str, what: str, steps: bool = False):
    """∇ of an expression in x, y, z as a function of points (m, d) → (m, d)."""
    import sympy

    syms = sympy.symbols("x y z", real=True)
    parts = [_numeric(sympy.diff(expr, v), text, f"∂{what}/∂{v}", steps) for v in syms]

    def grad(points):
        p = np.asarray(points, dtype=float)
        cols = _columns(p)
        return np.column_stack([f(*cols) for f in parts[: p.shape[1]]])

    grad.__doc__ = f"∇{what} = ({', '.join(str(f.expression) for f in parts)})"
    grad.expressions = tuple(f.expression for f in parts)
    return grad


def _constant_field(value: float):
    v = float(value)

    def fun(x, y, z=None):
        return np.full(np.broadcast_shapes(np.shape(x), np.shape(y), np.shape(z)), v)

    fun.__doc__ = f"constant {v:g}"
    return fun


def complete_problem(problem: Any) -> dict:
    """The fields of a :class:`~sphpetsc.problems.problem.Problem` that come from expressions:
    strings turned into numpy functions, and the missing f, g, g_N, g_R derived
    symbolically (see the module's notes), with ∇k and ∇u.

    Returns
    -------
    dict
        Field name → new value (only the fields that change).

    Raises
    ------
    ValueError
        One line for a bad expression, or data that cannot be derived.
    """
    import sympy

    x, y, z = sympy.symbols("x y z", real=True)
    nx, ny, nz = sympy.symbols("nx ny nz", real=True)
    out: dict = {}

    def symbolic(v, what):
        """The expression of a string, a number or a function made from one; else None."""
        if isinstance(v, str):
            return parse_expression(v, what)
        if is_number(v):
            return sympy.Integer(int(v)) if float(v).is_integer() else sympy.Float(float(v))
        return getattr(v, "expression", None)

    p = problem
    u = symbolic(p.exact, "exact")
    kx = sympy.Integer(1) if p.k is None else symbolic(p.k, "k")
    cx = sympy.Integer(0) if p.c is None else symbolic(p.c, "c")
    steps = any(has_step(e) for e in (u, kx, cx))  # the data have a jump: module notes
    if isinstance(p.exact, str):
        out["exact"] = _numeric(u, p.exact, "exact")
    for key, val, ex in (("k", p.k, kx), ("c", p.c, cx)):
        if isinstance(val, str):
            out[key] = _numeric(ex, val, key)
    if p.k_gradient is None and kx is not None:
        out["k_gradient"] = _numeric_gradient(kx, str(kx), "k", steps)
    if p.exact_gradient is None and u is not None:
        out["exact_gradient"] = _numeric_gradient(u, str(u), "u", steps)
    text = p.exact if isinstance(p.exact, str) else str(u)
    if isinstance(p.f, str):
        out["f"] = _numeric(parse_expression(p.f, "f"), p.f, "f")
    elif p.f is None:
        if u is None:
            raise ValueError("a problem needs f, or an exact solution given as an expression "
                             "to derive f = ∇·(k∇u) − c u from")
        for name, ex in (("k", kx), ("c", cx)):
            if ex is None:
                raise ValueError(f"f cannot be derived: the coefficient {name} is not an "
                                 "expression; pass f, or give it as an expression")
        if p.k is None and p.c is None:
            # Δu exactly as before (the same expression, so the same numbers)
            f_expr = sympy.diff(u, x, 2) + sympy.diff(u, y, 2) + sympy.diff(u, z, 2)
            out["f"] = _numeric(f_expr, text, "Δ(exact)", steps)
        else:
            f_expr = sum((sympy.diff(kx * sympy.diff(u, v), v) for v in (x, y, z)),
                         sympy.Integer(0)) - cx * u
            out["f"] = _numeric(f_expr, text, "∇·(k∇u) − c u", steps)
    if isinstance(p.g, str):
        out["g"] = _numeric(parse_expression(p.g, "g"), p.g, "g")
    elif p.g is None and u is not None:
        out["g"] = _numeric(u, text, "exact")
    bc = {}
    for tag, cond in p.bc.items():
        if isinstance(cond, Dirichlet):
            if isinstance(cond.g, str):
                cond = Dirichlet(_numeric(parse_expression(cond.g, f"g on {tag!r}"), cond.g,
                                          f"g on {tag!r}"))
            elif is_number(cond.g):
                cond = Dirichlet(_constant_field(cond.g))
            elif cond.g is not None and not callable(cond.g):
                raise ValueError(f"Dirichlet data on {tag!r} must be a function of the "
                                 "coordinates, an expression or a number, got "
                                 f"{type(cond.g).__name__}")
            bc[tag] = cond
            continue
        neumann = isinstance(cond, Neumann)
        data = cond.gn if neumann else cond.gr
        what = f"{'g_N' if neumann else 'g_R'} on {tag!r}"
        if isinstance(data, str):
            data = _numeric_boundary(parse_expression(data, what, normal=True), data, what)
        elif is_number(data):
            data = constant_data(data)
        elif data is None:
            if u is None or kx is None:
                raise ValueError(f"the {cond.kind} condition on {tag!r} needs its data "
                                 f"{what.split()[0]} (or an exact solution and k given as "
                                 "expressions to derive it from)")
            flux = kx * (sympy.diff(u, x) * nx + sympy.diff(u, y) * ny
                         + sympy.diff(u, z) * nz)
            expr = flux if neumann else flux + sympy.Float(float(cond.alpha)) * u
            data = _numeric_boundary(expr, text, what, steps)
        elif not callable(data):
            raise ValueError(f"{what} must be a function of (points, normals), an expression "
                             f"in x, y, nx, ny or a number, got {type(data).__name__}")
        bc[tag] = Neumann(data) if neumann else Robin(cond.alpha, data)
    out["bc"] = bc
    return out
