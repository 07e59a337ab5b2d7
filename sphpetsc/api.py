"""The pipeline, entered at any step: particles → :func:`assemble` → :class:`LinearSystem`
→ :meth:`LinearSystem.solve` → :class:`Solution` → :func:`write`.

    from mpi4py import MPI
    import sphpetsc

    parts = sphpetsc.make_particles(MPI.COMM_WORLD, sphpetsc.UnitSquare(), 100_000)
    system = sphpetsc.assemble(parts, sphpetsc.get_problem("u3"))   # .A, .b, numbering
    sol = system.solve(petsc_options={"ksp_monitor": None})           # a Solution
    sphpetsc.write(sol, "out/solution.pvtu")
    print(sol.delta, sol.iterations)                                  # the same on every rank

or in one call, ``sol = sphpetsc.solve(parts, problem, scheme)``. For a sequence of solves
on moving particles (an ISPH step), move ``system.particles.points`` and call
``system.update_positions(points)`` before the next ``system.solve()``: the partition, the
KSP and, while it holds, the AMG set-up are kept (docs/results/moving/). The particles
carry their communicator and domain (like a DOLFINx mesh), so no later call takes them
again.

This module is the public door; the steps live in :mod:`sphpetsc.pipeline`
(``assemble``, ``rows``, ``system``, ``solution``, ``direct``, ``moving``, ``checks``).
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from sphpetsc.collective import collective_errors
from sphpetsc.discretisation.baselines import BASELINES, Baseline
from sphpetsc.discretisation.schemes import PRESETS, get_scheme
from sphpetsc.particles.container import Particles
from sphpetsc.particles.layouts import generate
from sphpetsc.pipeline.assemble import assemble, solve
from sphpetsc.pipeline.checks import check_scale
from sphpetsc.pipeline.rows import Discretisation
from sphpetsc.pipeline.solution import Solution
from sphpetsc.pipeline.system import LinearSystem

__all__ = [
    "METHODS",
    "LinearSystem",
    "Solution",
    "assemble",
    "get_method",
    "make_particles",
    "solve",
    "write",
]

#: Every discretisation by name: the method's scheme presets, then the baselines.
METHODS = (*PRESETS, *BASELINES)


def get_method(name: str, **overrides: Any) -> Discretisation:
    """The scheme preset or baseline called ``name``; ``overrides`` (non-None) replace
    fields of a scheme preset (quadrature, interpolation, kappa, degree, neighbours, …).

    Examples
    --------
    >>> get_method("fd5").name
    'fd5'
    >>> get_method("lsq", kappa=3.0).kappa
    3.0
    """
    if name in BASELINES:
        return Baseline(name)
    if name in PRESETS:
        return get_scheme(name, **overrides)
    raise ValueError(f"method must be one of {list(METHODS)}, got {name!r}")


def make_particles(comm, domain, n: int, layout: str = "halton", seed: int = 0) -> Particles:
    """This rank's block of the particles of :func:`sphpetsc.particles.layouts.generate`, carrying
    ``comm`` and ``domain`` (collective: a bad argument raises on every rank).

    Every rank makes only its own contiguous block of ids; nothing global is built.
    """
    if isinstance(n, (int, np.integer)) and not isinstance(n, bool) and n > 0:
        # before generating n particles: the default scheme's stencil size, in the
        # domain's dimension (its memory model too)
        dim = int(getattr(domain, "dim", 2))
        check_scale(comm, int(n), None, get_scheme().in_dimension(dim).nonzeros_per_row,
                    dim=dim)
    with collective_errors(comm):
        parts = generate(domain, n, layout, seed, part=(comm.Get_rank(), comm.Get_size()))
    return replace(parts, comm=comm)


def write(solution: Solution, path, gradient: bool = True) -> str:
    """Write the solution as ``.vtu`` (one rank) or ``.vtu`` pieces + ``.pvtu`` (several);
    collective, all-or-nothing. Returns the path of the main file. ``gradient=False``
    leaves out ``grad_u``/``grad_error`` (:meth:`Solution.point_data`)."""
    from sphpetsc.io.vtu import write_solution

    return str(write_solution(path, solution.particles.points,
                              solution.point_data(gradient=gradient),
                              comm=solution.comm))
