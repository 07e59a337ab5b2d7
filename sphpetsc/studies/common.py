"""What every study shares: one solve by method name, rank-0 printing, CSV/Markdown."""

from __future__ import annotations

import csv
import functools
from pathlib import Path
from typing import Any, Callable, Iterable

from .. import api
from ..baselines import BASELINES, baseline_rows
from ..domain import Domain, UnitSquare
from ..output import atomic_write
from ..problems import get_problem
from ..schemes import PRESETS, get_scheme
from ..solver import Stages

__all__ = ["METHODS", "rank0_printer", "run_case", "write_csv", "write_text"]

#: Schemes of the method, then the baselines (FD5 needs the grid layout).
METHODS = (*PRESETS, *BASELINES)


def run_case(comm, method: str, solution: str, n: int, layout: str = "halton", seed: int = 0,
             domain: Domain | None = None, stages: Stages | None = None,
             log: Callable[[str], None] | None = None, **scheme_overrides: Any) -> dict:
    """Generate particles, solve with ``method`` (a scheme preset or a baseline), and return
    the summary dict (identical on all ranks; collective).

    ``scheme_overrides`` (quadrature, interpolation, kappa, degree, neighbours) apply to the
    method's presets only.
    """
    if method not in METHODS:
        raise ValueError(f"method must be one of {list(METHODS)}, got {method!r}")
    domain = domain or UnitSquare()
    stages = stages or Stages(comm)
    problem = get_problem(solution)
    with stages("particles"):
        parts = api.make_particles(comm, domain, n, layout, seed)
    if method in BASELINES:
        builder = functools.partial(baseline_rows, method)
        scheme = get_scheme("lsq")  # only sizes the first halo guess
        sol = api.solve(comm, domain, problem, scheme, parts, stages=stages, log=log,
                        rows_builder=builder, label=method)
    else:
        sol = api.solve(comm, domain, problem, get_scheme(method, **scheme_overrides), parts,
                        stages=stages, log=log)
    return sol.info


def rank0_printer(comm, quiet: bool = False, prefix: str = "") -> Callable[[str], None]:
    """A print that only rank 0 performs (and none with ``quiet``), each line after
    ``prefix``."""

    def say(msg: str) -> None:
        if not quiet and comm.Get_rank() == 0:
            print(f"{prefix}{msg}", flush=True)

    return say


def write_csv(path: str | Path, rows: Iterable[dict], columns: list[str]) -> Path:
    """Write rows (dicts) as CSV, atomically; call on one rank."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_write(path) as tmp, open(tmp, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=columns, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow(r)
    return path


def write_text(path: str | Path, text: str) -> Path:
    """Write a text file atomically; call on one rank."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_write(path) as tmp:
        Path(tmp).write_text(text)
    return path
