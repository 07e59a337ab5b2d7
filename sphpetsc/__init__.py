"""sphpetsc: a meshfree (modified SPH) Poisson solver on MPI + PETSc.

The pipeline (:mod:`sphpetsc.api`): particles → :func:`assemble` → :class:`LinearSystem`
→ ``.solve()`` → :class:`Solution` → :func:`write`, or :func:`solve` in one call. The
numerical core (kernel, quadrature, domain, particles, problems, interpolation, stencil,
schemes, baselines) is plain numpy/scipy and needs no MPI. The parallel layer
(:mod:`sphpetsc.parallel`, :mod:`sphpetsc.petsc`, :mod:`sphpetsc.io` and the pipeline
above them) imports mpi4py and petsc4py only when used.
"""

from typing import TYPE_CHECKING

#: Where each public name lives: it is imported from there on first use (PEP 562), so
#: ``import sphpetsc`` (and the command line, which starts with it) loads only what a run
#: touches; sympy, meshio, scipy's Delaunay and the geometry readers stay unloaded until
#: asked for.
_WHERE = {
    **dict.fromkeys([
        "METHODS", "LinearSystem", "Solution", "assemble", "get_method", "make_particles", "solve",
        "write",
    ], "api"),
    **dict.fromkeys(["Baseline"], "discretisation.baselines"),
    **dict.fromkeys(["Annulus", "Disk", "Rectangle", "UnitSquare"], "geometry.shapes"),
    **dict.fromkeys(["Domain"], "geometry.protocol"),
    **dict.fromkeys(["LShape", "Polygon"], "geometry.polygon"),
    **dict.fromkeys(["domain_from_spec"], "geometry.specs"),
    **dict.fromkeys(["delta", "l2_error"], "problems.errors"),
    **dict.fromkeys(["problem_from_strings"], "problems.expressions"),
    **dict.fromkeys(["read_mesh_geometry", "read_polygon_file"], "geometry.readers"),
    **dict.fromkeys(["read_particles"], "particles.files"),
    **dict.fromkeys(["LAYOUTS", "generate"], "particles.layouts"),
    **dict.fromkeys(["Particles"], "particles.container"),
    **dict.fromkeys(["from_arrays"], "particles.arrays"),
    **dict.fromkeys(["PAPER_SOLUTIONS", "Problem", "get_problem"], "problems.problem"),
    **dict.fromkeys(["CircleRule", "circle_rule"], "discretisation.circle_rules"),
    **dict.fromkeys(["PRESETS", "Scheme", "get_scheme"], "discretisation.schemes"),
    **dict.fromkeys(["solve_serial"], "discretisation.serial"),
    **dict.fromkeys(["LocalRows", "assemble_rows"], "discretisation.stencil"),
}


def __getattr__(name: str):
    where = _WHERE.get(name)
    if where is None:
        raise AttributeError(f"module 'sphpetsc' has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(f".{where}", __name__), name)
    globals()[name] = value  # later look-ups skip this function
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_WHERE))


if TYPE_CHECKING:  # for type checkers and IDEs: the names as plain imports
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
    from .discretisation.baselines import Baseline
    from .discretisation.circle_rules import CircleRule, circle_rule
    from .discretisation.schemes import PRESETS, Scheme, get_scheme
    from .discretisation.serial import solve_serial
    from .discretisation.stencil import LocalRows, assemble_rows
    from .geometry.polygon import LShape, Polygon
    from .geometry.protocol import Domain
    from .geometry.readers import read_mesh_geometry, read_polygon_file
    from .geometry.shapes import Annulus, Disk, Rectangle, UnitSquare
    from .geometry.specs import domain_from_spec
    from .particles.arrays import from_arrays
    from .particles.container import Particles
    from .particles.files import read_particles
    from .particles.layouts import LAYOUTS, generate
    from .problems.errors import delta, l2_error
    from .problems.expressions import problem_from_strings
    from .problems.problem import PAPER_SOLUTIONS, Problem, get_problem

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
