"""What every command line of the package shares: the parser, the flag types, the problem
and scheme flags, the PETSc-option split and a rank-0 printer.

Both :mod:`sphpetsc.cli.main` and the studies import this module; it imports neither.
"""

from __future__ import annotations

import argparse
from typing import Any, Callable

__all__ = [
    "Parser",
    "UsageError",
    "add_list_arg",
    "add_problem_args",
    "make_method",
    "nonneg_int",
    "parse_list",
    "positive_float",
    "positive_int",
    "rank0_printer",
    "scheme_flags",
    "solver_options",
    "split_petsc_args",
]

#: Option names (after an optional ``sphpetsc_``) that configure our KSP/PC: the CLI hands
#: them to the solve under our prefix, so ``-ksp_type cg`` works as petsc4py users expect.
SOLVER_OPTION_PREFIXES = ("ksp_", "pc_")


class UsageError(Exception):
    """Bad command-line input (exit code 2)."""


class Parser(argparse.ArgumentParser):
    """argparse that raises instead of printing usage, so errors are one line on rank 0."""

    def error(self, message):
        raise UsageError(f"{message} (see {self.prog} --help)")


def split_petsc_args(argv: list[str]) -> tuple[list[str], list[str]]:
    """Split argv into (ours, PETSc's): ``-word [value]`` goes to PETSc, ``--word`` is ours.

    A value is the next token if it does not start with ``-`` (negative numbers count as
    values).

    Examples
    --------
    >>> split_petsc_args(["--particles", "10", "-ksp_rtol", "1e-8", "-ksp_monitor"])
    (['--particles', '10'], ['-ksp_rtol', '1e-8', '-ksp_monitor'])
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


def solver_options(petsc_args: list[str], prefix: str = "sphpetsc_"
                   ) -> tuple[dict[str, str | None], list[str]]:
    """Split PETSc's arguments into our solver's options and the global rest.

    ``-ksp_*`` and ``-pc_*`` (with or without ``-sphpetsc_``) become a dict for the solve;
    everything else (``-log_view``, ``-options_left`` …) stays for PETSc's global database.

    Examples
    --------
    >>> solver_options(["-ksp_type", "cg", "-sphpetsc_ksp_monitor", "-log_view"])
    ({'ksp_type': 'cg', 'ksp_monitor': None}, ['-log_view'])
    """
    ours: dict[str, str | None] = {}
    rest: list[str] = []
    i = 0
    while i < len(petsc_args):
        name = petsc_args[i].lstrip("-")
        nxt = petsc_args[i + 1] if i + 1 < len(petsc_args) else None
        has_value = nxt is not None and (not nxt.startswith("-") or _is_number(nxt))
        bare = name[len(prefix):] if name.startswith(prefix) else name
        if bare.startswith(SOLVER_OPTION_PREFIXES):
            ours[bare] = nxt if has_value else None
        else:
            rest.append(petsc_args[i])
            if has_value:
                rest.append(nxt)
        i += 2 if has_value else 1
    return ours, rest


def _is_number(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True


def _int_at_least(lo: int, what: str) -> Callable[[str], int]:
    def parse(s: str) -> int:
        try:
            v = int(s)
        except ValueError:
            v = lo - 1
        if v < lo:
            raise argparse.ArgumentTypeError(f"must be a {what} integer, got {s!r}")
        return v

    return parse


positive_int = _int_at_least(1, "positive")
nonneg_int = _int_at_least(0, "non-negative")


def positive_float(s: str) -> float:
    """argparse type: a finite number > 0."""
    try:
        v = float(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a positive number, got {s!r}") from None
    if not (v > 0 and v < float("inf")):
        raise argparse.ArgumentTypeError(f"must be a positive number, got {s!r}")
    return v


def parse_list(text: str, allowed, what: str) -> list[str]:
    """``a,b,c`` → ['a', 'b', 'c'], each in ``allowed`` (else a one-line usage error).

    Examples
    --------
    >>> parse_list("lsq, fd5,lsq", ["lsq", "fd5", "p1fem"], "scheme")
    ['lsq', 'fd5']
    """
    items = [t.strip() for t in text.split(",") if t.strip()]
    if not items:
        raise argparse.ArgumentTypeError(f"give at least one {what} of {list(allowed)}")
    bad = [t for t in items if t not in allowed]
    if bad:
        raise argparse.ArgumentTypeError(
            f"unknown {what} {', '.join(map(repr, bad))}; choose from {list(allowed)}")
    return list(dict.fromkeys(items))


def add_list_arg(p: Any, flag: str, allowed, what: str, default=None, note: str = "") -> None:
    """A ``--flag a,b,c`` option whose items must be in ``allowed`` (default: all of them)."""
    allowed = list(allowed)
    p.add_argument(flag, type=lambda s: parse_list(s, allowed, what),
                   default=list(allowed if default is None else default), metavar="LIST",
                   help=f"comma-separated {what}s ({','.join(allowed)}){note}")


#: Interior particles of a run that names no count: with the default scheme (lsq4p) δ3 is
#: 4.4e-7 on 20,000 Halton particles, 200x below the 8.7e-5 that the first round's default
#: (lsq on 40,000) reached, in less time (README, "The default run").
DEFAULT_PARTICLES = 20_000


def add_problem_args(p: argparse.ArgumentParser,
                     particles_default: int | None = DEFAULT_PARTICLES,
                     baselines: bool = False) -> None:
    """The flags shared by every command that solves (``baselines``: ``--scheme`` also
    accepts fd5 and p1fem)."""
    from sphpetsc.api import METHODS
    from sphpetsc.discretisation.schemes import PRESETS, get_scheme
    from sphpetsc.particles.layouts import LAYOUTS
    from sphpetsc.problems.problem import PAPER_SOLUTIONS

    default = get_scheme().name
    g = p.add_argument_group("problem and discretisation")
    g.add_argument("--solution", choices=sorted(PAPER_SOLUTIONS), default="u3",
                   help="exact solution of the paper whose Δu is the right-hand side (u3)")
    if particles_default is not None:
        g.add_argument("--particles", type=positive_int, default=particles_default,
                       metavar="N", help=f"interior particles, i.e. unknowns ({particles_default})")
    g.add_argument("--layout", choices=LAYOUTS, default="halton",
                   help="particle placement (halton)")
    g.add_argument("--seed", type=nonneg_int, default=0, help="seed of jitter/halton (0)")
    g.add_argument("--scheme", choices=list(METHODS if baselines else PRESETS), default=default,
                   help=f"preset ({default}); see sphpetsc.discretisation.schemes for what "
                    "each one is")
    for f, kind, choices, text in scheme_flags():
        g.add_argument(f"--{f}", type=kind, choices=choices, default=None,
                       help=f"{text} (overrides the preset)")


def scheme_flags() -> list[tuple[str, Callable[[str], Any], list | None, str]]:
    """(field, argparse type, choices, help) of every
    :class:`~sphpetsc.discretisation.schemes.Scheme` field whose metadata offers it on the
    command line, in field order: a new field with a help text is a new flag."""
    import dataclasses

    from sphpetsc.discretisation.schemes import Scheme

    kinds: dict[str, Callable[[str], Any]] = {"int": positive_int, "float": positive_float,
                                              "str": str}
    out = []
    for f in dataclasses.fields(Scheme):
        if "help" not in f.metadata:
            continue
        choices = f.metadata.get("choices")
        kind = int if f.type == "int" and choices else kinds[str(f.type)]
        out.append((f.name, kind, None if choices is None else list(choices),
                    f.metadata["help"]))
    return out


def make_method(args: argparse.Namespace) -> Any:
    """The scheme (or baseline) the flags of :func:`add_problem_args` describe: the one
    scheme-from-flags function of the package."""
    from sphpetsc.api import get_method

    overrides = {f: getattr(args, f, None) for f, *_ in scheme_flags()}
    return get_method(args.scheme, **overrides)


def rank0_printer(comm: Any, quiet: bool = False, prefix: str = "") -> Callable[[str], None]:
    """A print that only rank 0 performs (and none with ``quiet``), each line after
    ``prefix``."""

    def say(msg: str) -> None:
        if not quiet and comm.Get_rank() == 0:
            print(f"{prefix}{msg}", flush=True)

    return say
