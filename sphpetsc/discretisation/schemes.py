"""Schemes: the choices that make a discretisation, as named presets.

========  ==========  =============  ==================  ==========  ==========  =====
preset    quadrature  interpolation  degree, neighbours  kernel      boundary    order
========  ==========  =============  ==================  ==========  ==========  =====
paper     21          nearest3       –                   brookshaw   shrink      –
robust    21          delaunay       –                   brookshaw   shrink      –
lsq       7           lsq            3, 20               brookshaw   shrink      2
lsq4      21          lsq            5, 30               corrected4  shrink      4
lsq6      43          lsq            7, 50               corrected6  shrink      6
lsq4p     21          lsqp           5, 45               corrected4  shrink      4
lsq6p     43          lsqp           7, 50               corrected6  shrink      6
========  ==========  =============  ==================  ==========  ==========  =====

Every preset uses h = κ·dx with κ = 2 (``smoothing="local"``: κ times each particle's own
spacing, for graded particles); every field can be overridden. :data:`DEFAULT_SCHEME`
(``lsq4p``) is the default: it reaches the default run's accuracy in the least time
(docs/results/bench/bench.md). ``lsq`` is the second-order scheme of the first round; the
linear rules (``paper``, ``robust``) do not converge when h shrinks with dx
(docs/method/method.md). ``lsq4``/``lsq6`` are the moment-corrected kernels of
docs/method/kernels.md with one fit per quadrature node; ``lsq4p``/``lsq6p`` fit once per
particle, a fraction of the cost and the nonzeros and more accurate at equal N
(docs/results/fit_per_particle/). Neighbour counts were measured
(docs/results/highorder/highorder.md), and so was BoomerAMG's strong threshold 0.5 of the
corrected kernels (``solver_options``, docs/results/amg_tuning/amg_tuning.md); ``lsq6p``
takes 0.7, which its rows on clustered and graded particles need.

Any particle set: ``lsq4p``'s 45 neighbours and local h remove the spurious modes that
uniform random, clustered and graded particles gave with 30 and the global h; every
least-squares preset refits its poor rows
(:data:`~sphpetsc.discretisation.quality.POOR_ROW_RATIO`) to more neighbours, and the
per-particle ones every fit whose Lebesgue constant exceeds 20 (``lebesgue``), the
per-node ones ``lsq4`` and ``lsq6`` every node's fit above 4.5 and 6
(docs/results/particle_sets/particle_sets.md). ``lsq`` and ``lsq6p`` take the banded h
(``smoothing="banded"``, :mod:`sphpetsc.discretisation.smoothing`): the global h wherever
a particle's own spacing is within 1.25× of the mean, the local one beyond, so Halton,
grid and jitter rows are the global rule's bit for bit (:data:`_BANDED`).
"""

from __future__ import annotations

import math
import numbers
from dataclasses import asdict, dataclass, field, fields, replace
from functools import cache

import numpy as np

from sphpetsc.discretisation import kernels
from sphpetsc.discretisation.ball_rules import ball_rule
from sphpetsc.discretisation.circle_rules import RULES, circle_rule
from sphpetsc.discretisation.kernels import KERNELS
from sphpetsc.discretisation.smoothing import NEAR_BOUNDARY, OUTSIDE_NODES, SMOOTHING
from sphpetsc.fit.interpolation import DEGREES, INTERPOLATIONS, LEAST_SQUARES, n_monomials

__all__ = ["BALL_RULES", "BOUNDARY_RULES", "DEFAULT_SCHEME", "LSQ_RADIUS_MARGIN",
           "NONZEROS_PER_ROW", "NONZEROS_PER_ROW_3D", "PLOT_STYLES", "PRESETS", "PRESETS_3D",
           "Scheme", "get_scheme"]

BOUNDARY_RULES = tuple(NEAR_BOUNDARY)

#: Nonzeros per matrix row of each preset (:attr:`Scheme.nonzeros_per_row`): ``lsq`` and
#: ``robust`` measured at N = 10^6 on Halton particles, ``paper`` on a 200 × 200 grid,
#: ``lsq4`` and ``lsq6`` at N = 20,000 Halton particles in the unit square; the
#: per-particle fits (their k neighbours and the widened ones) at 20,000 (``lsq4p``,
#: k = 45) and 1,000 (``lsq6p``) Halton particles (docs/results/memory/).
NONZEROS_PER_ROW: dict[str, float] = {"lsq": 51.0, "robust": 23.1, "paper": 20.6,
                                      "lsq4": 72.3, "lsq6": 104.5, "lsq4p": 44.3,
                                      "lsq6p": 47.0}

#: Nonzeros per row of the 3D presets (``Scheme(dim=3)``), measured through the pipeline
#: on Halton particles in the unit cube (docs/results/three_d/three_d.md).
NONZEROS_PER_ROW_3D: dict[str, float] = {"lsq4p": 80.0, "lsq": 33.0}

#: The ball rules by their node count (``Scheme.quadrature`` in 3D) → degree.
BALL_RULES: dict[int, int] = {15: 5, 77: 9, 235: 13}

#: The first halo radius of a least-squares scheme over the estimate of
#: :meth:`Scheme.initial_halo_radius`: lsq4p's rows reach 9.4 dx at the median and
#: 11.7 dx at most against the estimate's 9.0 dx; a few rows beyond it are rebuilt alone.
LSQ_RADIUS_MARGIN = 1.25

#: (colour, marker) of each method in the studies' plots (:attr:`Scheme.plot_style`).
PLOT_STYLES: dict[str, tuple[str, str]] = {
    "paper": ("tab:red", "v"), "robust": ("tab:orange", "D"), "lsq": ("tab:blue", "o"),
    "lsq4": ("tab:purple", "P"), "lsq6": ("tab:brown", "X"), "lsq4p": ("tab:pink", "p"),
    "lsq6p": ("tab:olive", "*")}


@dataclass(frozen=True)
class Scheme:
    """A complete choice of discretisation.

    Attributes
    ----------
    name : str
        The preset it came from (or ``custom``).
    quadrature : int
        Points of the circle rule, one of :data:`~sphpetsc.discretisation.circle_rules.RULES`.
    interpolation : str
        ``nearest3``, ``delaunay`` or ``lsq``.
    kappa : float
        h = κ · dx.
    degree, neighbours : int
        Polynomial degree (one of :data:`~sphpetsc.fit.interpolation.DEGREES`) and neighbour
        count of ``lsq`` (ignored by the linear rules).
    boundary : str
        Near-boundary rule: ``shrink`` (the paper's: h_i = min(h, dist(x_i, ∂D)/ρ_max)) or
        ``floor`` (the same, but h_i ≥ h/2; the quadrature points that then fall outside D
        take the least-squares fit's value; ``lsq`` interpolation only;
        docs/results/boundary/boundary.md).
    kernel : str
        The radial weight of the row, one of :data:`~sphpetsc.discretisation.kernels.KERNELS`:
        ``brookshaw`` (the paper's) or a moment-corrected one.
    smoothing : str
        ``global`` (h = κ·dx, dx the mean spacing; the paper's), ``local`` (h_i = κ·s_i,
        s_i the particle's own spacing from its nearest neighbours, smoothed; for graded
        particles) or ``banded`` (the global h unless s_i is 1.25× off dx, the local one
        beyond; for any particle set): :mod:`sphpetsc.discretisation.smoothing`. The
        boundary rule applies on top of any of them.
    solver_options : tuple of (str, str)
        PETSc options of this scheme's own (name without the leading dash → value), applied
        as defaults over the solver's and under the user's: e.g. BoomerAMG settings that
        suit the matrix of a corrected kernel.
    lebesgue : float
        A particle's fit (``lsqp``) whose Lebesgue constant max_j Σ_m |c_m(x_ij)| at
        its quadrature nodes exceeds this, or a node's fit (``lsq``, where it widens: from
        degree 5 on) whose Σ_m |c_m| does, is refitted to ⌈1.5 k⌉ neighbours (up to
        :data:`~sphpetsc.fit.interpolation.LEBESGUE_ROUNDS` times); ``inf``: never.
    """

    # ``metadata``: what a command line needs to offer the field as a flag (its choices
    # and help); the CLI generates one ``--field`` per field that has a help text.
    name: str = "lsq"
    quadrature: int = field(default=7, metadata={
        "choices": tuple(sorted(RULES)), "help": "circle rule points"})
    interpolation: str = field(default="lsq", metadata={
        "choices": tuple(INTERPOLATIONS), "help": "values at quadrature points"})
    kappa: float = field(default=2.0, metadata={
        "help": "h = kappa × mean particle spacing"})
    degree: int = field(default=3, metadata={
        "choices": tuple(DEGREES), "help": "least-squares polynomial degree"})
    neighbours: int = field(default=20, metadata={
        "help": "least-squares neighbours per fit"})
    boundary: str = field(default="shrink", metadata={
        "choices": BOUNDARY_RULES,
        "help": "near-boundary rule: shrink h_i to stay in D (shrink, the paper's) or keep "
                "h_i ≥ h/2 with the fit valuing nodes outside D (floor)"})
    kernel: str = field(default="brookshaw", metadata={
        "choices": tuple(KERNELS), "help": "kernel of the Laplacian integral"})
    smoothing: str = field(default="global", metadata={
        "choices": tuple(SMOOTHING),
        "help": "h_i = kappa × the mean spacing (global), × each particle's own spacing, "
                "smoothed (local: for graded particles), or the global one unless the own "
                "spacing is 1.25× off the mean (banded: for any particle set)"})
    solver_options: tuple[tuple[str, str], ...] = ()
    lebesgue: float = field(default=float("inf"), metadata={
        "help": "refit a fit (lsqp: a particle's; lsq from degree 5: a node's) whose "
                "Lebesgue constant exceeds this"})
    #: The dimension of the rows (no flag: it is the domain's, :meth:`in_dimension`).
    dim: int = 2

    def __post_init__(self):
        if self.dim not in (2, 3):
            raise ValueError(f"dim must be 2 or 3, got {self.dim!r}")
        rules = RULES if self.dim == 2 else tuple(BALL_RULES)
        if self.quadrature not in rules:
            what = "circle" if self.dim == 2 else "ball"
            raise ValueError(f"quadrature must be one of {list(rules)} ({what} rule "
                             f"points), got {self.quadrature!r}")
        if self.dim == 3 and self.interpolation not in LEAST_SQUARES:
            raise ValueError(f"interpolation {self.interpolation!r} is 2D only; in 3D the "
                             f"values come from least-squares fits ({list(LEAST_SQUARES)})")
        if self.interpolation not in INTERPOLATIONS:
            raise ValueError(
                f"interpolation must be one of {list(INTERPOLATIONS)}, got {self.interpolation!r}"
            )
        k = self.kappa
        if isinstance(k, bool) or not isinstance(k, numbers.Real) or not 0 < k < float("inf"):
            raise ValueError(f"kappa must be a positive number (h = kappa·dx), got {k!r}")
        object.__setattr__(self, "kappa", float(k))
        if self.boundary not in BOUNDARY_RULES:
            raise ValueError(
                f"boundary must be one of {list(BOUNDARY_RULES)}, got {self.boundary!r}"
            )
        if self.boundary in OUTSIDE_NODES and self.interpolation not in LEAST_SQUARES:
            raise ValueError(f"boundary {self.boundary!r} puts quadrature points outside D, "
                             f"which only a least-squares fit can value; use interpolation "
                             f"'lsq' or boundary 'shrink'")
        opts = self.solver_options
        if isinstance(opts, dict):
            opts = tuple(opts.items())
        try:
            opts = tuple((str(k), str(v)) for k, v in opts)
        except (TypeError, ValueError):
            raise ValueError("solver_options must be pairs (PETSc option name without the "
                             f"dash, value), got {self.solver_options!r}") from None
        if any(k.startswith("-") or not k for k, _ in opts):
            raise ValueError(f"solver_options: option names go without the leading dash, "
                             f"got {[k for k, _ in opts]!r}")
        object.__setattr__(self, "solver_options", opts)
        if self.smoothing not in SMOOTHING:
            raise ValueError(f"smoothing must be one of {list(SMOOTHING)}, got "
                             f"{self.smoothing!r}")
        lb = self.lebesgue
        if isinstance(lb, bool) or not isinstance(lb, numbers.Real) or not lb > 1:
            raise ValueError(f"lebesgue must be a number > 1 (a bound on Σ|c|), got {lb!r}")
        object.__setattr__(self, "lebesgue", float(lb))
        if self.kernel not in KERNELS:
            raise ValueError(f"kernel must be one of {list(KERNELS)}, got {self.kernel!r}")
        if self.interpolation in LEAST_SQUARES:
            if not _is_int(self.degree) or self.degree not in DEGREES:
                raise ValueError(f"degree must be one of {list(DEGREES)}, got {self.degree!r}")
            nm = n_monomials(self.degree, self.dim)
            if not _is_int(self.neighbours) or self.neighbours < nm:
                raise ValueError(
                    f"neighbours must be an integer ≥ {nm} for a degree-{self.degree} "
                    f"least-squares fit in {self.dim}D, got {self.neighbours!r}"
                )
            if self.dim == 3 and self.interpolation != "lsqp":
                raise ValueError(f"interpolation {self.interpolation!r} has no 3D path yet; "
                                 "3D fits are per particle ('lsqp')")

    def as_dict(self) -> dict:
        d = asdict(self)
        if self.interpolation not in LEAST_SQUARES:
            d.pop("degree")
            d.pop("neighbours")
        if self.smoothing == "global":  # the default: summaries read as before
            d.pop("smoothing")
        if self.lebesgue == float("inf"):
            d.pop("lebesgue")
        if self.solver_options:
            d["solver_options"] = dict(self.solver_options)
        else:
            d.pop("solver_options")
        if self.dim == 2:  # the default: 2D summaries read as before
            d.pop("dim")
        return d

    def in_dimension(self, dim: int) -> Scheme:
        """This scheme for rows in ``dim`` dimensions (the domain's).

        In 2D, the scheme itself. In 3D, the fields left at their 2D preset's value take
        the 3D preset's (:data:`PRESETS_3D`: its measured neighbour count, ball rule and
        fit), and the fields a caller changed stay; a changed circle rule becomes the ball
        rule of the same degree. A scheme whose preset has no 3D form is one line.

        Examples
        --------
        >>> s = get_scheme("lsq4p", kappa=2.5).in_dimension(3)
        >>> s.dim, s.quadrature, s.neighbours, s.kappa
        (3, 77, 85, 2.5)
        """
        if dim == self.dim:
            return self
        if dim != 3 or self.dim != 2:
            raise ValueError(f"a {self.dim}D scheme cannot be used in {dim}D")
        base, three = PRESETS.get(self.name), PRESETS_3D.get(self.name)
        if base is not None and three is None:
            raise ValueError(f"scheme {self.name!r} has no 3D form; the 3D presets are "
                             f"{list(PRESETS_3D)}")
        if base is None:  # a custom scheme: its own fields, the rule mapped
            three, base = replace(self, quadrature=77, dim=3), self
        changes = {f.name: getattr(three, f.name) for f in fields(self)
                   if getattr(self, f.name) == getattr(base, f.name)}
        if self.quadrature != base.quadrature:
            degree = circle_rule(self.quadrature).degree
            ball = [n for n, d in BALL_RULES.items() if d == degree]
            if not ball:
                raise ValueError(f"the {self.quadrature}-point circle rule (degree {degree}) "
                                 f"has no ball rule of its degree; 3D rules: "
                                 f"{ {n: d for n, d in BALL_RULES.items()} } (points: degree)")
            changes["quadrature"] = ball[0]
        changes["dim"] = 3
        return replace(self, **changes)

    @property
    def rule(self):
        """The quadrature rule of the rows: the circle rule (2D) or the ball rule of
        ``quadrature`` points (3D)."""
        if self.dim == 2:
            return circle_rule(self.quadrature)
        return _ball_rule(BALL_RULES[self.quadrature])

    def row_nodes(self) -> tuple[np.ndarray, np.ndarray]:
        """The rule's off-centre nodes ξ_j (P, d) and their weights B_j w(ρ_j) (P,): the
        kernel's exact-fraction weights of the rows' dimension (the centre adds nothing:
        u(x_i) − u_i = 0)."""
        rule = self.rule
        off = rule.radii > 0.0
        if self.dim == 2:
            w = kernels.node_weights(self.kernel, rule.weights[off], rule.radii[off])
        else:  # kernels3d imports sympy (1.2 s of a 2D run's start-up): 3D runs only
            from sphpetsc.discretisation import kernels3d

            w = kernels3d.node_weights(self.kernel, rule.weights[off], rule.radii[off], 3)
        return rule.points[off], w

    @property
    def nonzeros_per_row(self) -> float:
        """Nonzeros per row of −Δ_h, measured for the preset this scheme is named after
        (:data:`NONZEROS_PER_ROW`; a custom scheme takes ``lsq``'s): the memory guard's
        stencil size; :data:`NONZEROS_PER_ROW_3D` in 3D)."""
        table = NONZEROS_PER_ROW if self.dim == 2 else NONZEROS_PER_ROW_3D
        return table.get(self.name, table["lsq"])

    def initial_halo_radius(self, spacing: float) -> float:
        """A first halo radius for particles of mean spacing ``spacing``: h·ρ_max plus
        the expected reach of the interpolation rule (the pipeline grows it if a row
        reaches further)."""
        h = self.kappa * spacing * self.rule.rho_max
        margin = 1.0
        if self.interpolation in LEAST_SQUARES:
            k = self.neighbours + 8
            margin = LSQ_RADIUS_MARGIN
        elif self.interpolation == "nearest3":
            k = 8
        else:
            k = 12
        if self.dim == 2:
            return margin * (h + 1.5 * np.sqrt(k / np.pi) * spacing + spacing)
        # the k-th neighbour's distance: k particles fill a ball of that radius
        return margin * (h + 1.5 * (k / (4.0 / 3.0 * math.pi)) ** (1.0 / 3.0) * spacing
                         + spacing)

    @property
    def plot_style(self) -> tuple[str, str]:
        """(matplotlib colour, marker) of this preset in the studies' plots."""
        return PLOT_STYLES.get(self.name, ("gray", "."))


@cache
def _ball_rule(degree: int):
    return ball_rule(degree)


def _is_int(v) -> bool:
    return isinstance(v, (int, np.integer)) and not isinstance(v, bool)


#: BoomerAMG for the moment-corrected kernels' matrices (module doc).
_CORRECTED_AMG = (("pc_hypre_boomeramg_strong_threshold", "0.5"),)
#: ``lsq4p``'s: the same, smoothing in natural order instead of C points then F points
#: (``no_CF``), backward l1-Gauss-Seidel on the way down and forward on the way up. hypre's
#: C/F-ordered sweep costs about two natural ones: PC setup + solve, CPU, 2 ranks, Halton,
#: 2·10^5: 3.09 s C/F, 2.19 s this (22 / 23 iterations); 10^6: 10.6 s C/F, 6.76 s this
#: (26 / 25 iterations) (docs/results/amg_tuning/amg_tuning.md). Forward
#: down alone took 108 iterations on 200,000 graded particles (C/F: 34); reversed 36, and
#: every particle set at 2,000 / 20,000 / 200,000 stays within 2 iterations of C/F with
#: the same δ (docs/results/amg_tuning/particle_sets.md).
_CORRECTED4P_AMG = (*_CORRECTED_AMG, ("pc_hypre_boomeramg_no_CF", "true"),
                    ("pc_hypre_boomeramg_relax_type_down", "backward-l1-Gauss-Seidel"),
                    ("pc_hypre_boomeramg_relax_type_up", "l1-Gauss-Seidel"))
#: ``lsq6p``'s: a higher strong threshold. Its rows on clustered and graded particles took
#: 82 and 89 iterations at 0.5 against Halton's 39 (20,000 particles, 2 ranks, the same
#: matrices): 64 and 72 at 0.7 (Halton 43, jitter 38), 127 and 142 at 0.25, 108 and 117
#: with two sweeps; the rows, and so δ, are the same
#: (docs/results/particle_sets/particle_sets.md).
#: With the banded h (:data:`_BANDED`) 0.8 was measured and not taken: at 200,000 it gives
#: uniform random particles 107 iterations instead of 128, but clustered 133 instead of
#: 122, graded 110 instead of 94 and Halton 76 instead of 61 (2,000 / 20,000 / 200,000:
#: 35 / 52 / 76 against 35 / 43 / 61), slowing ordered and clustered sets to pass one set.
_CORRECTED6_AMG = (("pc_hypre_boomeramg_strong_threshold", "0.7"),)

#: ``lsq`` and ``lsq6p`` take the banded h (module doc). 200,000 particles, 2 ranks, GMRES +
#: BoomerAMG iterations / δ, global -> banded: ``lsq`` clustered 34 / 3.4e-4 -> 27 / 1.1e-4
#: (limit 2× Halton's 15), graded 29 / 2.7e-4 -> 25 / 1.0e-4, uniform random 24 -> 24
#: (1.348e-5 -> 1.342e-5); ``lsq6p`` clustered 256 / 4.0e-11 -> 122 / 2.4e-11 (Halton 61),
#: graded 133 / 2.5e-11 -> 94 / 1.8e-11, random 123 -> 128 (98 % of uniform random
#: particles are inside the band: still over 2× Halton's 61, :data:`_CORRECTED6_AMG`);
#: Halton the same to every digit. At 20,000 and
#: 2,000 every cell keeps its target, clustered and graded δ 1.2-3× smaller (``lsq``
#: clustered 26 -> 22). The local h of ``lsq`` costs Halton 17-23 % in δ; ``lsq4``'s
#: graded rows at 2,000 took 105 iterations with the band (33 without; Halton 23) and
#: ``lsq6``'s clustered ones at 200,000 176 (156), so both keep the global h
#: (docs/results/particle_sets/particle_sets.md).
_BANDED = "banded"

#: The per-particle presets refit a particle whose fit has a Lebesgue constant above this
#: at its nodes (module doc): no fit of Halton or grid particles reaches it (largest 17 for
#: degree 7 at k = 50, 5.3 for degree 5 at k = 45, 8,000 particles), while the median fit
#: of uniform random particles has 14 (degree 7) and clustered ones up to 10⁵.
_LEBESGUE = 20.0
#: The per-node presets refit a node's fit above a bound of their own: ``lsq4`` 4.5,
#: ``lsq6`` 6 (10 for both before, 20 before that). With 10, at 20,000 particles, 2 ranks,
#: lsq4 took 111 / 144 / 129 iterations on uniform random / clustered / graded particles
#: against Halton's 28; with 6 49 / 52 / 58, 5 40 / 46 / 48, 4.5 39 / 45 / 47 (Halton 29),
#: 4 32 / 39 / 46, while at 2,000 5 gave graded 118 (10: 45; 6: 38; 4.5: 33; 4: 29).
#: lsq6 with 6: 84 / 62 / 75, jitter 158 -> 25, disk-grid 152 -> 38 (Halton 46 -> 45).
#: Fits of ordered particles rarely reach the bounds: Halton, grid, jitter and SPH-like
#: keep their δ (lsq4 Halton 20,000: 5.75e-7 / 5.82e-7 / 6.00e-7 / 6.34e-7 with 6 / 5 /
#: 4.5 / 4 against 5.72e-7 with 10; grid the same), while a tighter bound widens more
#: fits of disordered sets and costs them up to 2× in δ (lsq4 random 20,000: 8.4e-7 ->
#: 1.8e-6 with 4.5, the δ of MUMPS LU on the same rows)
#: (docs/results/particle_sets/particle_sets.md).
_LEBESGUE_LSQ4 = 4.5
_LEBESGUE_LSQ6 = 6.0
#: The bound an interpolation takes when it replaces a preset's own (:func:`get_scheme`).
_INTERPOLATION_LEBESGUE = {"lsqp": _LEBESGUE, "lsqpa": _LEBESGUE}

PRESETS: dict[str, Scheme] = {
    "paper": Scheme("paper", quadrature=21, interpolation="nearest3"),
    "robust": Scheme("robust", quadrature=21, interpolation="delaunay"),
    "lsq": Scheme("lsq", quadrature=7, interpolation="lsq", degree=3, neighbours=20,
                  smoothing=_BANDED),
    "lsq4": Scheme("lsq4", quadrature=21, interpolation="lsq", degree=5, neighbours=30,
                   kernel="corrected4", solver_options=_CORRECTED_AMG, lebesgue=_LEBESGUE_LSQ4),
    "lsq6": Scheme("lsq6", quadrature=43, interpolation="lsq", degree=7, neighbours=50,
                   kernel="corrected6", solver_options=_CORRECTED_AMG, lebesgue=_LEBESGUE_LSQ6),
    # 45 neighbours and the local h: what keeps its rows and its solve good on any
    # particle set (module doc, docs/results/particle_sets/particle_sets.md)
    "lsq4p": Scheme("lsq4p", quadrature=21, interpolation="lsqp", degree=5, neighbours=45,
                    kernel="corrected4", smoothing="local", solver_options=_CORRECTED4P_AMG,
                    lebesgue=_LEBESGUE),
    "lsq6p": Scheme("lsq6p", quadrature=43, interpolation="lsqp", degree=7, neighbours=50,
                    kernel="corrected6", smoothing=_BANDED, solver_options=_CORRECTED6_AMG,
                    lebesgue=_LEBESGUE),
}


#: The 3D forms of the presets (:meth:`Scheme.in_dimension`), measured in
#: docs/results/three_d/three_d_orders.md: ``lsq4p`` fits a quintic per particle to 85
#: neighbours (56 monomials; the 2D 45 cannot determine it) with the 77-node ball rule of
#: degree 9 and, as in 2D, the local h, the Lebesgue refit and the widening of poor rows
#: (the particle-set rule carried to 3D, docs/results/three_d/disorder.md): on 20,000
#: clustered particles in the cube, 2 ranks, the global h took 188 GMRES + AMG iterations
#: with 279 nonzeros per row (96 rows still poor after three widenings), the local h 99
#: with 138 (48), the same δ 5e-8; Halton and uniform random particles solve alike with
#: either (3,000: δ 1.081e-7 / 1.081e-7 and 2.696e-7 / 2.693e-7; 118 neighbours cost
#: uniform random particles 1.9× in δ at 10,000); ``lsq`` is
#: the second-order row of 3D: Brookshaw's kernel on the 15-node rule of degree 5 with a
#: cubic per particle to 36 (the per-node cubic of 2D costs 15–25× more in 3D for the
#: same order). ``lsq6p`` (120 monomials, a 235-node rule) has no 3D form yet.
PRESETS_3D: dict[str, Scheme] = {
    "lsq": Scheme("lsq", quadrature=15, interpolation="lsqp", degree=3, neighbours=36,
                  dim=3),
    "lsq4p": Scheme("lsq4p", quadrature=77, interpolation="lsqp", degree=5, neighbours=85,
                    kernel="corrected4", smoothing="local", solver_options=_CORRECTED_AMG,
                    lebesgue=_LEBESGUE, dim=3),
}

#: The preset of the CLI and of every library call that is given no scheme (module doc).
DEFAULT_SCHEME = "lsq4p"


def get_scheme(name: str = DEFAULT_SCHEME, **overrides) -> Scheme:
    """The preset ``name`` (default :data:`DEFAULT_SCHEME`) with fields replaced by the
    non-None ``overrides``.

    Examples
    --------
    >>> get_scheme("paper", kappa=3.0).kappa
    3.0
    >>> get_scheme().name
    'lsq4p'
    """
    if name not in PRESETS:
        raise ValueError(f"scheme must be one of {list(PRESETS)}, got {name!r}")
    fields = {k: v for k, v in overrides.items() if v is not None}
    interp = fields.get("interpolation", PRESETS[name].interpolation)
    if interp != PRESETS[name].interpolation and "lebesgue" not in fields:
        # a bound was measured for its fit (per node 10, per particle 20): another fit
        # takes its own (lsq4's 10 on the anchored per-particle fit: 700 Halton particles,
        # delta 2.5e-3 -> 6.7e-2; with 20, 2.0e-3)
        fields["lebesgue"] = _INTERPOLATION_LEBESGUE.get(interp, float("inf"))
    return replace(PRESETS[name], **fields) if fields else PRESETS[name]
