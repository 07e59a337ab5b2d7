"""Command line: ``mpiexec -n 2 python -m sphpetsc [COMMAND] [--options] [-petsc_options]``.

Our own flags are ``--long-options``; every single-dash option (``-ksp_monitor``,
``-pc_type lu``, ``-log_view`` …) goes unchanged to PETSc's options database.

Commands: ``solve`` (the default), ``table1``, ``convergence``, ``bench``.
"""

from __future__ import annotations

import argparse
import json
import sys

__all__ = ["main", "split_petsc_args"]

COMMANDS = ("solve", "table1", "convergence", "bench")


class UsageError(Exception):
    """Bad command-line input (exit code 2)."""


class _Parser(argparse.ArgumentParser):
    """argparse that raises instead of printing usage, so errors are one line on rank 0."""

    def error(self, message):
        raise UsageError(f"{message} (see {self.prog} --help)")


def split_petsc_args(argv: list[str]) -> tuple[list[str], list[str]]:
    """Split argv into (ours, PETSc's): ``-word [value]`` goes to PETSc, ``--word`` is ours.

    A value is the next token if it does not start with ``-`` (negative numbers count as
    values).
    """
    ours, petsc = [], []
    i = 0
    while i < len(argv):
        tok = argv[i]
        if tok.startswith("-") and not tok.startswith("--") and len(tok) > 2 and tok[1].isalpha():
            petsc.append(tok)
            nxt = argv[i + 1] if i + 1 < len(argv) else None
            if nxt is not None and (not nxt.startswith("-") or _is_number(nxt)):
                petsc.append(nxt)
                i += 1
        else:
            ours.append(tok)
        i += 1
    return ours, petsc


def _is_number(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True


def _int_at_least(lo: int, what: str):
    def parse(s: str) -> int:
        try:
            v = int(s)
        except ValueError:
            v = lo - 1
        if v < lo:
            raise argparse.ArgumentTypeError(f"must be a {what} integer, got {s!r}")
        return v

    return parse


_positive_int = _int_at_least(1, "positive")
_nonneg_int = _int_at_least(0, "non-negative")


def _positive_float(s: str) -> float:
    try:
        v = float(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a positive number, got {s!r}") from None
    if not (v > 0 and v < float("inf")):
        raise argparse.ArgumentTypeError(f"must be a positive number, got {s!r}")
    return v


def add_problem_args(p: argparse.ArgumentParser, particles_default: int | None = 40_000):
    """The flags shared by every command that solves."""
    from .interpolation import INTERPOLATIONS
    from .particles import LAYOUTS
    from .problems import PAPER_SOLUTIONS
    from .quadrature import RULES
    from .schemes import PRESETS

    g = p.add_argument_group("problem and discretisation")
    g.add_argument("--solution", choices=sorted(PAPER_SOLUTIONS), default="u3",
                   help="exact solution of the paper whose Δu is the right-hand side (u3)")
    if particles_default is not None:
        g.add_argument("--particles", type=_positive_int, default=particles_default,
                       metavar="N", help=f"interior particles, i.e. unknowns ({particles_default})")
    g.add_argument("--layout", choices=LAYOUTS, default="halton",
                   help="particle placement (halton)")
    g.add_argument("--seed", type=_nonneg_int, default=0, help="seed of jitter/halton (0)")
    g.add_argument("--scheme", choices=list(PRESETS), default="lsq",
                   help="preset: paper = 21-pt + nearest3, robust = 21-pt + delaunay, "
                        "lsq = 7-pt + cubic least squares (lsq)")
    g.add_argument("--quadrature", type=int, choices=RULES, default=None,
                   help="circle rule points (overrides the preset)")
    g.add_argument("--interpolation", choices=INTERPOLATIONS, default=None,
                   help="values at quadrature points (overrides the preset)")
    g.add_argument("--kappa", type=_positive_float, default=None,
                   help="h = kappa × mean particle spacing (2)")
    g.add_argument("--degree", type=int, choices=(1, 2, 3, 4), default=None,
                   help="lsq polynomial degree (3)")
    g.add_argument("--neighbours", type=_positive_int, default=None,
                   help="lsq neighbours per fit (20)")


def _build_parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog="sphpetsc",
        description="Meshfree (modified SPH) Poisson solver on MPI + PETSc/hypre. "
                    "Commands: solve (default), table1, convergence, bench. "
                    "Single-dash options (-ksp_monitor, -pc_type lu, -log_view, ...) go to PETSc.",
        epilog="Example: mpiexec -n 2 python -m sphpetsc --particles 100000 -ksp_monitor",
    )
    add_problem_args(p)
    o = p.add_argument_group("output")
    o.add_argument("--output", default="sphpetsc-output/", metavar="PATH",
                   help="a .vtu or .pvtu file name, or a folder (sphpetsc-output/)")
    o.add_argument("--no-output", action="store_true", help="write no VTU files")
    o.add_argument("--summary", metavar="FILE", default=None,
                   help="also write the JSON summary here")
    o.add_argument("--quiet", action="store_true",
                   help="no progress lines (the summary is printed)")
    return p


def make_scheme(args):
    from .schemes import get_scheme

    return get_scheme(args.scheme, quadrature=args.quadrature, interpolation=args.interpolation,
                      kappa=args.kappa, degree=args.degree, neighbours=args.neighbours)


def run_solve(comm, args, stages) -> dict:
    """The default command: one solve, its files and its summary."""
    from . import api, parallel
    from .domain import UnitSquare
    from .output import resolve_output, write_json
    from .problems import get_problem
    from .studies.common import rank0_printer

    say = rank0_printer(comm, args.quiet, prefix="sphpetsc: ")
    scheme = make_scheme(args)
    problem = get_problem(args.solution)
    domain = UnitSquare()
    out_path = None
    if not args.no_output:
        out_path = resolve_output(args.output, comm.Get_size())
    say(f"{args.solution} on the unit square, {args.particles} {args.layout} particles, "
        f"scheme {scheme.name} ({scheme.quadrature}-point, {scheme.interpolation}, "
        f"kappa {scheme.kappa:g}), {comm.Get_size()} rank(s)")
    with stages("particles"), parallel.collective_errors(comm):
        parts = api.make_particles(comm, domain, args.particles, args.layout, args.seed)
    sol = api.solve(comm, domain, problem, scheme, parts, stages=stages, log=say)
    info = sol.info
    say(f"solved: {info['iterations']} iterations, {info['converged_reason']}, "
        f"delta {info['delta']:.3e}")
    if out_path is not None:
        with stages("output"):
            api.write(sol, out_path)
        info["times"]["output"] = stages.reduced()["output"]
    else:
        info["output"] = None
    info["peak_rss_mb"] = comm.allgather(round(api._rss_mb(), 1))
    if args.summary and comm.Get_rank() == 0:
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
    from .solver import init_petsc

    init_petsc([sys.argv[0], *petsc_args])
    from mpi4py import MPI

    comm = MPI.COMM_WORLD
    rank = comm.Get_rank()
    try:
        if command == "solve":
            args = _build_parser().parse_args(ours)
            from .solver import Stages

            run_solve(comm, args, Stages(comm))
        else:
            from . import studies

            studies.main(command, comm, ours)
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


