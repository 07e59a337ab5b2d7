"""sphpetsc: a meshfree (modified SPH) Poisson solver on MPI + PETSc.

The pipeline (:mod:`sphpetsc.api`): particles → :func:`assemble` → :class:`LinearSystem`
→ ``.solve()`` → :class:`Solution` → :func:`write`, or :func:`solve` in one call. The
numerical core (kernel, quadrature, domain, particles, problems, interpolation, stencil,
schemes, baselines) is plain numpy/scipy and needs no MPI. The parallel layer
(:mod:`sphpetsc.parallel`, :mod:`sphpetsc.solver`, :mod:`sphpetsc.output`) imports mpi4py
and petsc4py only when used.
"""

from .api import (
    METHODS,
    LinearSystem,
    Solution,
    assemble,
    get_method,
    make_particles,
    solve,
    write,
)
from .baselines import Baseline
from .domain import Annulus, Disk, Domain, LShape, Polygon, Rectangle, UnitSquare, domain_from_spec
from .errors import delta, l2_error
from .expressions import problem_from_strings
from .geometry_io import read_mesh_geometry, read_particles, read_polygon_file
from .particles import LAYOUTS, Particles, from_arrays, generate
from .problems import PAPER_SOLUTIONS, Problem, get_problem
from .quadrature import CircleRule, circle_rule
from .schemes import PRESETS, Scheme, get_scheme
from .serial import solve_serial
from .stencil import LocalRows, assemble_rows

__version__ = "0.1.0"

__all__ = [
    "LAYOUTS",
    "METHODS",
    "PAPER_SOLUTIONS",
    "PRESETS",
    "Annulus",
    "Baseline",
    "CircleRule",
    "Disk",
    "Domain",
    "LShape",
    "LinearSystem",
    "LocalRows",
    "Particles",
    "Polygon",
    "Problem",
    "Rectangle",
    "Scheme",
    "Solution",
    "UnitSquare",
    "assemble",
    "assemble_rows",
    "circle_rule",
    "delta",
    "domain_from_spec",
    "from_arrays",
    "generate",
    "get_method",
    "get_problem",
    "get_scheme",
    "l2_error",
    "make_particles",
    "problem_from_strings",
    "read_mesh_geometry",
    "read_particles",
    "read_polygon_file",
    "solve",
    "solve_serial",
    "write",
]
