"""Problems ∇·(k ∇u) − c u = f in D with conditions on the tagged parts of ∂D.

Δu = f with u = g on all of ∂D (the paper's problem, u1–u4) is the case k = 1, c = 0 and
no ``bc``. Each tag of the domain (:func:`sphpetsc.geometry.protocol.boundary_tags`) may carry one
condition:

* :class:`Dirichlet`: u = g;
* :class:`Neumann`: k ∂u/∂n = g_N (n the outward unit normal);
* :class:`Robin`: k ∂u/∂n + α u = g_R, α > 0.

Tags not named stay Dirichlet with the problem's g; ``all`` names every tag (a tag named
as well overrides it). Interior data are functions of the coordinates, ``(x, y)`` in 2D
and ``(x, y, z)`` in 3D (every column of the points); the data of Neumann and
Robin conditions are functions of ``(points (m, d), normals (m, d))``, since g_N = k ∇u·n
needs the normal. Strings are expressions (:mod:`sphpetsc.problems.symbolic`): given the exact
solution and k as expressions, f = ∇·(k∇u) − c u, g, g_N and g_R are derived symbolically.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Mapping

import numpy as np

from sphpetsc.geometry.protocol import ALL, boundary_tags, check_tag_name
from sphpetsc.problems.conditions import (
    KINDS,
    Condition,
    Dirichlet,
    Field,
    Neumann,
    Robin,
    is_number,
    parse_bc,
    parse_condition,
)
from sphpetsc.problems.symbolic import complete_problem

# the conditions live in .conditions; their names are here too, where callers found them
__all__ = ["DIRICHLET", "INTERIOR", "KINDS", "K_FORMS", "NEUMANN", "PAPER_SOLUTIONS", "ROBIN",
           "Condition", "Dirichlet", "Neumann", "ParticleConditions", "Problem", "Robin",
           "get_problem", "parse_bc", "parse_condition"]


def _symbolic(v) -> bool:
    """Whether ``v`` needs :mod:`sphpetsc.problems.symbolic`: a string, or a function made from
    one (it has an ``expression``) that derived data may need."""
    return isinstance(v, str) or getattr(v, "expression", None) is not None


@dataclass(frozen=True)
class Problem:
    """The problem ∇·(k ∇u) − c u = f in D with conditions on ∂D.

    Parameters
    ----------
    f : callable or str, optional
        Right-hand side f(x, y) (f(x, y, z) in 3D; vectorised over arrays), or an
        expression. Default:
        ∇·(k∇u) − c u of ``exact`` (an expression, like k and c then).
    g : callable or str, optional
        Dirichlet values g(x, y). Default: ``exact``.
    exact : callable or str, optional
        The exact solution, if known (errors, ``u_exact`` output, derived data).
    name : str
        A label for summaries.
    k : callable, str, float or ndarray, optional
        The coefficient k > 0: k(x, y), an expression (∇k is then symbolic), a number, or
        one value per particle indexed by global particle id (length N + N_b). Default 1.
    c : callable, str or float, optional
        The coefficient c ≥ 0 of −c u (what an implicit time step needs). Default 0.
    bc : mapping of str to condition, optional
        Tag → :class:`Dirichlet`, :class:`Neumann`, :class:`Robin` or a kind spec
        (``"neumann"``, ``"robin:2"``). Tags not named are Dirichlet; ``all`` is every tag.
    k_form : {'product', 'flux'}, optional
        How the rows take a varying k. ``'product'``: k ΔP + ∇k·∇P of the particle's fit
        (the order of the scheme, for a smooth k; per-particle schemes only). ``'flux'``:
        Σ_j w_j k̄_ij (P(x_ij) − u_i)/h², k̄_ij the harmonic mean of k at the particle and
        at the quadrature node (for a smooth k lsq4p keeps its order in it, the per-node
        lsq does not and is refused; the form for a k that jumps, whose ∇k is a delta the
        product form cannot hold, which any scheme takes: bounded there but not
        converging, a few per cent on the page's inclusion). Default: ``'flux'``
        when k is an expression with a ``step``, else ``'product'``
        (docs/results/boundary_conditions/boundary_conditions.md, "k inclusion").

    Raises
    ------
    ValueError
        One line for a bad expression, a condition or a coefficient that is not one, a
        missing f, or Neumann/Robin data that cannot be derived.

    Examples
    --------
    >>> p = Problem(exact="x**2 + y**2", k="1 + x", bc={"left": "neumann"})
    >>> float(p.rhs(np.array([[0.5, 0.5]]))[0])  # ∇·((1 + x) ∇u) = 4 (1 + x) + 2 x
    7.0
    """

    f: Field | str | None = None
    g: Field | str | None = None
    exact: Field | str | None = None
    name: str = "user"
    # k may be an array and bc is a dict: neither takes part in the hash
    k: Field | str | float | np.ndarray | None = field(default=None, hash=False)
    c: Field | str | float | None = None
    bc: Mapping[str, Any] = field(default_factory=dict, hash=False)
    #: ∇k as a function of points (m, d) → (m, d), when k is an expression or a number
    #: (set from k; None if k is a plain callable or a per-particle array).
    k_gradient: Callable[[np.ndarray], np.ndarray] | None = field(default=None, repr=False)
    #: ∇u of the exact solution, points (m, d) → (m, d), when it is an expression.
    exact_gradient: Callable[[np.ndarray], np.ndarray] | None = field(default=None,
                                                                        repr=False)
    k_form: str | None = None

    def __post_init__(self):
        if not isinstance(self.bc, Mapping):
            raise ValueError(f"bc must be a mapping tag → condition, got {type(self.bc).__name__}")
        bc = {}
        for tag, cond in self.bc.items():
            name = tag if tag == ALL else check_tag_name(tag)
            bc[name] = parse_condition(cond)
        object.__setattr__(self, "bc", bc)
        self._check_coefficient("k", self.k)
        self._check_coefficient("c", self.c)
        if is_number(self.c) and self.c < 0:
            raise ValueError(f"the coefficient c must be ≥ 0, got c={self.c!r}")
        if is_number(self.k) and not self.k > 0:
            raise ValueError(f"the coefficient k must be > 0, got k={self.k!r}")
        needs = (any(_symbolic(v) for v in (self.f, self.g, self.exact, self.k, self.c))
                 or self.f is None
                 or any(_needs_data(c) for c in bc.values()))
        if needs:
            for key, val in complete_problem(self).items():
                object.__setattr__(self, key, val)
        elif self.k_gradient is None and (self.k is None or is_number(self.k)):
            object.__setattr__(self, "k_gradient", _zero_gradient)
        self._set_k_form()
        for key in ("f", "g", "exact"):
            val = getattr(self, key)
            if val is not None and not callable(val):
                raise ValueError(f"problem {key} must be a function of the coordinates or an "
                                 f"expression string, got {type(val).__name__}")

    def _set_k_form(self) -> None:
        """Resolve ``k_form`` (its default by k's expression), one line if it is wrong."""
        form = self.k_form
        if form is None:
            from sphpetsc.problems.symbolic import has_step

            form = "flux" if has_step(getattr(self.k, "expression", None)) else "product"
        if form not in K_FORMS:
            raise ValueError(f"k_form must be one of {', '.join(K_FORMS)}, got {form!r}")
        if form == "flux" and isinstance(self.k, np.ndarray):
            raise ValueError("k_form='flux' needs k at any point (a function or an "
                             "expression), not one value per particle")
        object.__setattr__(self, "k_form", form)

    @staticmethod
    def _check_coefficient(what: str, v) -> None:
        if v is None or callable(v) or isinstance(v, str) or is_number(v):
            return
        if what == "k" and isinstance(v, np.ndarray):
            if v.ndim != 1 or not np.issubdtype(v.dtype, np.number):
                raise ValueError(f"k as an array must hold one number per particle (by "
                                 f"global id), got shape {v.shape} of {v.dtype}")
            return
        raise ValueError(f"the coefficient {what} must be a function of the coordinates, an "
                         f"expression, a number{' or a per-particle array' if what == 'k' else ''}"
                         f", got {type(v).__name__}")

    @classmethod
    def from_solution(cls, u: Field, laplacian: Field, name: str = "user") -> Problem:
        """A manufactured problem: f = Δu, g = u, exact = u."""
        return cls(f=laplacian, g=u, exact=u, name=name)

    # -- values

    def rhs(self, points: np.ndarray) -> np.ndarray:
        return _evaluate(self.f, points, "f")

    def boundary_values(self, points: np.ndarray) -> np.ndarray:
        if self.g is None:
            raise ValueError("this problem has no Dirichlet values g (pass g, or exact)")
        return _evaluate(self.g, points, "g")

    def exact_values(self, points: np.ndarray) -> np.ndarray | None:
        return None if self.exact is None else _evaluate(self.exact, points, "exact")

    @property
    def is_laplace(self) -> bool:
        """True for today's problem: k = 1, c = 0 and Dirichlet on every tag."""
        return (self.k is None and self.c is None
                and all(isinstance(c, Dirichlet) and c.g is None for c in self.bc.values()))

    def k_values(self, points: np.ndarray, ids: np.ndarray | None = None) -> np.ndarray:
        """k at ``points`` (a per-particle k: at global ``ids``), checked to be > 0.

        Raises
        ------
        ValueError
            One line naming a point where k is not a finite number > 0.
        """
        pts = np.asarray(points, dtype=float)
        if self.k is None:
            return np.ones(len(pts))
        if is_number(self.k):
            return np.full(len(pts), float(self.k))
        if isinstance(self.k, np.ndarray):
            if ids is None:
                raise ValueError("k is given per particle: its values need the particles' "
                                 "global ids")
            ids = np.asarray(ids)
            if len(ids) and (ids.min() < 0 or ids.max() >= len(self.k)):
                raise ValueError(f"k is given for {len(self.k)} particles, but a particle has "
                                 f"id {int(ids.max())}")
            val = np.asarray(self.k[ids], dtype=float)
        else:
            val = _evaluate(self.k, pts, "k")
        bad = ~(val > 0) | ~np.isfinite(val)
        if np.any(bad):
            i = int(np.flatnonzero(bad)[0])
            raise ValueError(f"the coefficient k must be > 0 in D; k = {val[i]:.6g} at "
                             f"({', '.join(f'{v:.6g}' for v in pts[i])})")
        return val

    def c_values(self, points: np.ndarray) -> np.ndarray:
        """c at ``points``, checked to be ≥ 0 (one line naming a point if not)."""
        pts = np.asarray(points, dtype=float)
        if self.c is None:
            return np.zeros(len(pts))
        if is_number(self.c):
            return np.full(len(pts), float(self.c))
        val = _evaluate(self.c, pts, "c")
        bad = ~(val >= 0)
        if np.any(bad):
            i = int(np.flatnonzero(bad)[0])
            raise ValueError(f"the coefficient c must be ≥ 0 in D; c = {val[i]:.6g} at "
                             f"({', '.join(f'{v:.6g}' for v in pts[i])})")
        return val

    def k_gradient_values(self, points: np.ndarray) -> np.ndarray | None:
        """∇k at ``points`` ((m, d)), or None when k has no symbolic gradient (a plain
        callable or a per-particle array: the discretisation must fit it)."""
        if self.k_gradient is None:
            return None
        return np.asarray(self.k_gradient(np.asarray(points, dtype=float)), dtype=float)

    # -- conditions

    def conditions(self, tag_names) -> tuple[Condition, ...]:
        """The condition of each tag id of a domain (``tag_names``: its
        :func:`~sphpetsc.geometry.protocol.boundary_tags`, or a domain).

        Raises
        ------
        ValueError
            One line for a tag the domain does not have, naming the domain's tags.
        """
        names = tuple(tag_names) if not hasattr(tag_names, "distance") else boundary_tags(
            tag_names)
        unknown = [t for t in self.bc if t != ALL and t not in names]
        if unknown:
            raise ValueError(f"unknown boundary tag {unknown[0]!r}; this domain's tags are "
                             f"{', '.join((ALL, *names))}")
        default = self.bc.get(ALL, Dirichlet())
        return tuple(self.bc.get(t, default) for t in names)

    def particle_conditions(self, particles) -> ParticleConditions:
        """The condition of every particle of ``particles`` (all, or a rank's own and
        halo particles), with its data.

        The corner rule: a boundary particle takes its tag's condition, except at a corner
        between two tags (``corner_tags``) where the other side is Dirichlet and its own is
        not: then the Dirichlet side's condition wins (a known value is the safe choice
        where the data meet). Between two flux conditions the particle keeps its own
        side's, evaluated with its (bisector) normal; for data derived from an exact
        solution that is k ∇u·n there, exactly. A particle the user flagged Dirichlet
        (``particles.dirichlet``) is Dirichlet with its value, or the problem's g where
        the value is NaN.

        Raises
        ------
        ValueError
            An unknown tag (naming the domain's tags), particles without tags, or data
            that is not finite.
        """
        conds = self.conditions(particles.tag_names)
        n = len(particles)
        b = np.asarray(particles.boundary)
        kind = np.full(n, INTERIOR, dtype=np.int8)
        tag = np.full(n, -1, dtype=np.int16)
        data = np.full(n, np.nan)
        alpha = np.zeros(n)
        if b.any():
            if particles.tags is None:
                raise ValueError("these particles carry no boundary tags (built by hand); "
                                 "call with_tags() first")
            code = np.array([_code(c) for c in conds], dtype=np.int8)
            tag[b] = particles.tags[b]
            ct = particles.corner_tags
            wins = b & (ct >= 0)
            wins[wins] = (code[ct[wins]] == DIRICHLET) & (code[tag[wins]] != DIRICHLET)
            tag[wins] = ct[wins]
            kind[b] = code[tag[b]]
        pts = np.asarray(particles.points, dtype=float)
        flagged = (np.zeros(n, dtype=bool) if particles.dirichlet is None
                   else np.asarray(particles.dirichlet, dtype=bool))
        kind[flagged] = DIRICHLET
        tag[flagged] = -1
        for t, cond in enumerate(conds):
            sel = np.flatnonzero((tag == t) & ~flagged)
            if len(sel) == 0:
                continue
            nrm = None if particles.normals is None else particles.normals[sel]
            data[sel] = self.condition_values(cond, pts[sel], nrm)
            if isinstance(cond, Robin):
                alpha[sel] = float(cond.alpha)
        if flagged.any():
            given = np.asarray(particles.dirichlet_values, dtype=float)[flagged]
            vals = given.copy()
            use_g = np.isnan(given)
            if use_g.any():
                vals[use_g] = self.boundary_values(pts[flagged][use_g])
            data[flagged] = vals
        return ParticleConditions(kind, tag, data, alpha)

    def condition_values(self, cond: Condition, points: np.ndarray,
                         normals: np.ndarray | None = None) -> np.ndarray:
        """The data of ``cond`` at boundary ``points``: g for Dirichlet (the problem's g
        if the condition has none), g_N or g_R (at ``normals``) for Neumann or Robin."""
        pts = np.asarray(points, dtype=float)
        if isinstance(cond, Dirichlet):
            return self.boundary_values(pts) if cond.g is None else _evaluate(cond.g, pts,
                                                                              "g")
        data = cond.gn if isinstance(cond, Neumann) else cond.gr
        what = "g_N" if isinstance(cond, Neumann) else "g_R"
        if data is None:
            raise ValueError(f"the {cond.kind} condition has no data {what}")
        if normals is None:
            raise ValueError(f"{what} needs the boundary normals")
        nrm = np.asarray(normals, dtype=float)
        val = np.broadcast_to(np.asarray(data(pts, nrm), dtype=float), (len(pts),))
        if not np.all(np.isfinite(val)):
            bad = pts[~np.isfinite(val)][0]
            raise ValueError(f"the {cond.kind} data {what} is not finite at "
                             f"({', '.join(f'{v:g}' for v in bad)})")
        return np.array(val)


#: The forms of the rows for a varying k (:attr:`Problem.k_form`).
K_FORMS = ("product", "flux")

#: Condition codes of :class:`ParticleConditions`.
INTERIOR, DIRICHLET, NEUMANN, ROBIN = -1, 0, 1, 2


@dataclass(frozen=True)
class ParticleConditions:
    """What each particle's row is, from a problem's conditions and the particles' tags.

    Attributes
    ----------
    kind : ndarray of int8, shape (n,)
        ``INTERIOR`` (−1: an unknown with the PDE's row), ``DIRICHLET`` (0: a known value),
        ``NEUMANN`` (1) or ``ROBIN`` (2): an unknown whose row is the condition.
    tag : ndarray of int16, shape (n,)
        The tag whose condition applies (−1 at interior particles and at particles the
        user flagged Dirichlet).
    data : ndarray, shape (n,)
        g at Dirichlet particles, g_N or g_R (at the particle's normal) at Neumann and
        Robin ones; NaN at interior particles.
    alpha : ndarray, shape (n,)
        α at Robin particles, 0 elsewhere.
    """

    kind: np.ndarray
    tag: np.ndarray
    data: np.ndarray
    alpha: np.ndarray

    @property
    def unknown(self) -> np.ndarray:
        """True where the value is an unknown (interior, Neumann and Robin particles)."""
        return self.kind != DIRICHLET


def _code(cond: Condition) -> int:
    return DIRICHLET if isinstance(cond, Dirichlet) else NEUMANN if isinstance(
        cond, Neumann) else ROBIN


def _needs_data(cond: Condition) -> bool:
    """Whether a condition's data is missing or given as something to convert."""
    if isinstance(cond, Dirichlet):
        return cond.g is not None and not callable(cond.g)
    data = cond.gn if isinstance(cond, Neumann) else cond.gr
    return data is None or not callable(data)


def _zero_gradient(points: np.ndarray) -> np.ndarray:
    return np.zeros(np.shape(points))



def _evaluate(fun: Field, points: np.ndarray, what: str) -> np.ndarray:
    """``fun`` of every coordinate column, f(x, y) in 2D and f(x, y, z) in 3D."""
    pts = np.asarray(points, dtype=float)
    if pts.ndim != 2:
        pts = pts.reshape(len(pts), -1)
    cols = pts.T
    val = np.broadcast_to(np.asarray(fun(*cols), dtype=float), (len(pts),))
    if not np.all(np.isfinite(val)):
        bad = pts[~np.isfinite(val)][0]
        names = ", ".join("xyz"[: pts.shape[1]]) if pts.shape[1] <= 3 else "x"
        raise ValueError(f"problem function {what}({names}) is not finite at "
                         f"({', '.join(f'{v:g}' for v in bad)})")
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
