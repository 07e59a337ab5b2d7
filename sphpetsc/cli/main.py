"""Command line: ``mpiexec -n 2 python -m sphpetsc [COMMAND] [--options] [-petsc_options]``.

Our own flags are ``--long-options``; single-dash options go to PETSc. Solver options
(``-ksp_*``, ``-pc_*``, as petsc4py users write them, or with our prefix
``-sphpetsc_ksp_*``) configure our KSP and PC for this solve only; the others
(``-log_view``, ``-options_left`` …) go to PETSc's global options database.

Commands: ``solve`` (the default), ``table1``, ``convergence``, ``bench``.
"""

from __future__ import annotations

import json
import sys

import numpy as np

from sphpetsc.cli.options import (
    Parser,
    UsageError,
    add_problem_args,
    make_method,
    rank0_printer,
    solver_options,
    split_petsc_args,
)

__all__ = ["main"]

COMMANDS = ("solve", "table1", "convergence", "bench")


def _build_parser() -> Parser:
    p = Parser(
        prog="sphpetsc",
        description="Meshfree (modified SPH) Poisson solver on MPI + PETSc/hypre. "
                    "Commands: solve (default), table1, convergence, bench. "
                    "Single-dash options go to PETSc: solver ones (-ksp_*, -pc_*, also written "
                    "-sphpetsc_ksp_*) to our KSP, the others (-log_view, ...) to PETSc itself.",
        epilog="Examples: mpiexec -n 2 python -m sphpetsc --particles 100000 -ksp_monitor; "
               "... --domain annulus:0,0,0.3,1 --exact \"log(sqrt(x**2+y**2)) + x*y**2\" "
               "--plot annulus.png; ... --domain mesh:plate.msh --exact \"x*y\"; "
               "... --particles-file particles.vtu --exact \"x + y\"",
    )
    add_problem_args(p)
    from sphpetsc.api import METHODS
    from sphpetsc.geometry.specs import DOMAIN_SPECS

    d = p.add_argument_group("your domain, problem and particles")
    d.add_argument("--domain", metavar="SPEC", default=None,
                   help="the domain D (square); e.g. " + "; ".join(
                       f"{example} ({what})" for _, example, what in DOMAIN_SPECS))
    d.add_argument("--exact", metavar="EXPR", default=None,
                   help="the solution u(x, y), e.g. \"exp(x)*sin(y)\": f = Δu (symbolic), g = u; "
                        "replaces --solution")
    d.add_argument("--f", metavar="EXPR", default=None, help="the source f(x, y) of Δu = f")
    d.add_argument("--g", metavar="EXPR", default=None, help="the boundary values g(x, y)")
    d.add_argument("--bc", metavar="TAG:KIND", action="append", default=None,
                   help="the condition on a tagged part of the boundary (repeatable): KIND "
                        "dirichlet, neumann or robin:ALPHA (k du/dn + ALPHA u = g_R); tags "
                        "not named stay Dirichlet; 'all' names every tag. E.g. --bc "
                        "left:neumann --bc top:robin:2")
    d.add_argument("--k", metavar="EXPR", default=None,
                   help="the coefficient k(x, y) > 0 of div(k grad u) - c u = f (1)")
    d.add_argument("--c", metavar="EXPR", default=None,
                   help="the coefficient c(x, y) >= 0 (0)")
    d.add_argument("--gn", metavar="EXPR", default=None,
                   help="with --f/--g: g_N (or g_R) of the Neumann (Robin) parts, an "
                        "expression in x, y, z, nx, ny, nz (with --exact: derived)")
    d.add_argument("--particles-file", metavar="FILE", default=None,
                   help="particles from a file: .npy/.csv (x, y[, boundary]) or any mesh "
                        "meshio reads (points, optional 'boundary' field); each rank keeps "
                        "its share")

    s = p.add_argument_group("solver")
    s.add_argument("--pmat", choices=["A", *METHODS], default="A",
                   help="matrix BoomerAMG is built from: A itself (default), or a sparser "
                        "discretisation on the same particles (robust, p1fem, ...)")
    o = p.add_argument_group("output")
    o.add_argument("--output", default="sphpetsc-output/", metavar="PATH",
                   help="a .vtu or .pvtu file name, or a folder (sphpetsc-output/)")
    o.add_argument("--no-output", action="store_true", help="write no VTU files")
    o.add_argument("--no-gradient", action="store_true",
                   help="take no gradient: no grad_u and grad_error in the VTU files and "
                        "no grad_error in the summary (its fits cost about as much as the "
                        "stencil)")
    o.add_argument("--summary", metavar="FILE", default=None,
                   help="also write the JSON summary here")
    o.add_argument("--plot", metavar="FILE.png", default=None,
                   help="draw u (and the error, when known) over the domain into a PNG; in "
                        "3D the mid-plane slices x, y, z of u and |u - u_exact| with the "
                        "domain's section")
    o.add_argument("--quiet", action="store_true",
                   help="no progress lines (the summary is printed)")
    return p


def _problem(args):
    """The problem the flags name: expressions (--exact / --f / --g) or a paper solution."""
    from sphpetsc.problems.expressions import problem_from_strings
    from sphpetsc.problems.problem import get_problem

    extra = [f"--{k}" for k in ("bc", "k", "c", "gn") if getattr(args, k, None)]
    try:
        if args.exact or args.f or args.g:
            return problem_from_strings(exact=args.exact, f=args.f, g=args.g, k=args.k,
                                        c=args.c, bc=args.bc, gn=args.gn)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    if extra:
        raise UsageError(f"{', '.join(extra)} need the problem as expressions: --exact EXPR "
                         "(or --f EXPR --g EXPR)")
    return get_problem(args.solution)


def _check_problem(comm, parts, problem) -> None:
    """Bad conditions or coefficients as one usage line on every rank, before anything is
    written: an unknown tag, --bc on particles without tags, k ≤ 0 or c < 0 somewhere."""
    why = None
    try:
        if problem.bc and parts.n_boundary and parts.tags is None:
            raise ValueError("--bc names parts of the boundary, but these particles carry "
                             "no boundary tags (give a --domain that tags them, or tags in "
                             "the particle file)")
        problem.conditions(parts.tag_names)
        problem.k_values(parts.points, parts.ids)
        problem.c_values(parts.points)
    except ValueError as exc:
        why = str(exc)
    whys = [w for w in comm.allgather(why) if w is not None]
    if whys:
        raise UsageError(whys[0])


def _particles(comm, args, stages):
    """This rank's particles: from --particles-file, or generated in --domain."""
    from sphpetsc import api
    from sphpetsc.geometry.shapes import UnitSquare
    from sphpetsc.geometry.specs import domain_from_spec

    domain = domain_from_spec(args.domain) if args.domain else None
    with stages("particles"):
        if args.particles_file:
            from sphpetsc.particles.files import read_particles  # (meshio only for files)

            return read_particles(args.particles_file, domain=domain, comm=comm)
        return api.make_particles(comm, domain or UnitSquare(), args.particles, args.layout,
                                  args.seed)


def _plot(comm, sol, path: str, problem) -> None:
    """Gather (at most ~200,000 of) the interior values to rank 0 and draw them."""
    from sphpetsc.collective import collective_errors
    from sphpetsc.io.plotting import plot_solution

    p = sol.particles
    n_all = max(p.n_interior, 1)
    step = max(1, n_all // 200_000)
    keep = ~p.boundary & (p.ids % step == 0)
    pieces = comm.gather((p.points[keep], sol.u[keep],
                          None if sol.exact is None else sol.exact[keep],
                          p.points[p.boundary], sol.u[p.boundary]), root=0)
    with collective_errors(comm, "plot"):
        if comm.Get_rank() == 0:
            pts, u, ex, bp, bu = (np.concatenate(list(x)) if x[0] is not None else None
                                  for x in zip(*pieces))
            plot_solution(path, pts, u, p.domain, exact=ex, boundary=(bp, bu),
                          title=f"{problem.name}, {sol.meta.get('scheme')}, "
                                f"{p.n_interior:,} particles")


def run_solve(comm, args, stages, petsc_options: dict | None = None) -> dict:
    """The default command: one solve, its files and its summary."""
    from sphpetsc import api
    from sphpetsc.pipeline.memory import peak_rss_mb

    say = rank0_printer(comm, args.quiet, prefix="sphpetsc: ")
    scheme = make_method(args)
    problem = _problem(args)
    if args.plot and not str(args.plot).lower().endswith(".png"):
        raise UsageError(f"--plot needs a .png file name, got {args.plot!r}")
    parts = _particles(comm, args, stages)
    _check_problem(comm, parts, problem)
    out_path = None
    if not args.no_output:
        from sphpetsc.io.paths import check_writable

        # before the solve: a read-only or full folder is found now, not after it
        out_path = check_writable(args.output, comm)
    say(f"{problem.name} on {parts.domain!r}, {parts.n_interior} {parts.layout} particles, "
        f"scheme {scheme.name} ({scheme.quadrature}-point, {scheme.interpolation}, "
        f"kappa {scheme.kappa:g}), {comm.Get_size()} rank(s)")
    pmat = None if args.pmat == "A" else api.get_method(args.pmat)
    sol = api.solve(parts, problem, scheme, petsc_options=petsc_options, preconditioner=pmat,
                    stages=stages, log=say)
    say(f"solved: {sol.iterations} iterations, {sol.converged_reason}"
        + ("" if sol.delta is None else f", delta {sol.delta:.3e}"))
    if not args.no_gradient and sol.values is not None and sol.values.degree is not None:
        sol.gradient_error()  # collective: every rank, before the summary
    info = sol.to_dict()
    info["output"] = None
    if out_path is not None:
        with stages("output"):
            info["output"] = api.write(sol, out_path, gradient=not args.no_gradient)
        info["times"]["output"] = stages.reduced()["output"]
    if args.plot:
        _plot(comm, sol, args.plot, problem)
        info["plot"] = args.plot
    info["peak_rss_mb"] = comm.allgather(round(peak_rss_mb(), 1))
    if args.summary and comm.Get_rank() == 0:
        from sphpetsc.io.files import write_json

        write_json(args.summary, info)
    if comm.Get_rank() == 0:
        print(json.dumps(info, indent=2), flush=True)
        if info.get("output"):
            print(f"sphpetsc: wrote {info['output']} (open it in ParaView)", flush=True)
    return info


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit code."""
    argv = list(sys.argv[1:] if argv is None else argv)
    ours, petsc_args = split_petsc_args(argv)
    command = "solve"
    if ours and ours[0] in COMMANDS:
        command = ours.pop(0)
    from sphpetsc.petsc.solver import init_petsc

    # solver options (-ksp_*, -pc_*) go to our KSP under its prefix; the rest to PETSc
    ksp_options, global_args = solver_options(petsc_args)
    init_petsc([sys.argv[0], *global_args])
    from mpi4py import MPI

    comm = MPI.COMM_WORLD
    rank = comm.Get_rank()
    try:
        if command == "solve":
            args = _build_parser().parse_args(ours)
            from sphpetsc.petsc.solver import Stages

            run_solve(comm, args, Stages(comm), ksp_options or None)
        else:
            from sphpetsc import studies

            studies.main(command, comm, ours, ksp_options or None)
    except SystemExit as exc:  # --help
        return int(exc.code or 0)
    except UsageError as exc:
        if rank == 0:
            print(f"sphpetsc: error: {exc}", file=sys.stderr, flush=True)
        return 2
    except (ValueError, RuntimeError, OSError, NotImplementedError) as exc:
        if rank == 0:
            print(f"sphpetsc: error: {exc}", file=sys.stderr, flush=True)
        return 1
    except Exception as exc:  # a bug, possibly on one rank only: never leave the others waiting
        import traceback

        traceback.print_exc()
        print(f"sphpetsc: internal error on rank {rank}: {exc}", file=sys.stderr, flush=True)
        if comm.Get_size() > 1:
            comm.Abort(3)
        return 3
    return 0


