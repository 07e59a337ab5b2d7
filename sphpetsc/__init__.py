"""sphpetsc: a meshfree (modified SPH) Poisson solver on MPI + PETSc.

The numerical core (kernel, quadrature, domain, particles, problems, interpolation,
stencil, schemes) is plain numpy/scipy and needs no MPI. The parallel layer
(:mod:`sphpetsc.parallel`, :mod:`sphpetsc.solver`, :mod:`sphpetsc.output`) imports mpi4py
and petsc4py only when used.
"""

from .api import Solution, make_particles, solve, write
from .domain import Domain, Rectangle, UnitSquare
from .errors import delta, l2_error
from .particles import LAYOUTS, Particles, from_arrays, generate
from .problems import PAPER_SOLUTIONS, Problem, get_problem
from .quadrature import CircleRule, circle_rule
from .schemes import PRESETS, Scheme, get_scheme
from .serial import solve_serial
from .stencil import LocalRows, assemble_rows

__version__ = "0.1.0"

__all__ = [
    "LAYOUTS",
    "PAPER_SOLUTIONS",
    "PRESETS",
    "CircleRule",
    "Domain",
    "LocalRows",
    "Particles",
    "Problem",
    "Rectangle",
    "Scheme",
    "Solution",
    "UnitSquare",
    "assemble_rows",
    "circle_rule",
    "delta",
    "from_arrays",
    "generate",
    "get_problem",
    "get_scheme",
    "l2_error",
    "make_particles",
    "solve",
    "solve_serial",
    "write",
]
