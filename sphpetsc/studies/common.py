"""What every study shares: one solve by method name, CSV/Markdown writers."""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any, Callable, Iterable

from sphpetsc import api
from sphpetsc.api import METHODS
from sphpetsc.geometry.protocol import Domain
from sphpetsc.geometry.shapes import UnitSquare
from sphpetsc.io.files import atomic_write
from sphpetsc.petsc.solver import Stages
from sphpetsc.problems.problem import get_problem

__all__ = ["METHODS", "RESULTS", "results_dir", "run_case", "write_csv", "write_text"]

#: Where the studies' pages live, one folder per study (run from the repository's root).
RESULTS = Path("docs") / "results"


def results_dir(study: str) -> Path:
    """The folder of ``study``'s results pages: ``docs/results/<study>``."""
    return RESULTS / study


def run_case(comm, method: str, solution: str, n: int, layout: str = "halton", seed: int = 0,
             domain: Domain | None = None, stages: Stages | None = None,
             log: Callable[[str], None] | None = None, petsc_options: dict | None = None,
             **scheme_overrides: Any) -> dict:
    """Generate particles, solve with ``method`` (a scheme preset or a baseline), and return
    the summary dict (identical on all ranks; collective).

    ``scheme_overrides`` (quadrature, interpolation, kappa, degree, neighbours) apply to the
    method's presets only.
    """
    disc = api.get_method(method, **scheme_overrides)
    stages = stages or Stages(comm)
    with stages("particles"):
        parts = api.make_particles(comm, domain or UnitSquare(), n, layout, seed)
    sol = api.solve(parts, get_problem(solution), disc, petsc_options=petsc_options,
                    stages=stages, log=log)
    return sol.to_dict()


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
