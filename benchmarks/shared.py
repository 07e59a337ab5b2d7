"""What the benchmark scripts share: the results folder, the MPI environment, portable paths.

A benchmark runs as ``python benchmarks/NAME.py``, so this folder is first on its
``sys.path`` and ``from shared import ...`` finds this module without any path set-up.
Helpers that tests use as well live in the package (``sphpetsc.studies.particle_sets``).
"""

from __future__ import annotations

import os
import shlex
from pathlib import Path

from sphpetsc.studies.processes import shell_exports

ROOT = Path(__file__).resolve().parents[1]
#: One folder per study: ``docs/results/<study>/`` holds its page and its data.
RESULTS = ROOT / "docs" / "results"


def results(study: str, name: str) -> Path:
    """``docs/results/<study>/<name>``: a study's default output path."""
    return RESULTS / study / name


def mpi_env(path: Path = ROOT / "scripts" / "mpienv") -> dict[str, str]:
    """The variables ``scripts/mpienv`` exports (the one copy of the MPI environment, read
    by :func:`sphpetsc.studies.processes.shell_exports` as the tests read it)."""
    return shell_exports(path)


#: ``scripts/mpienv``'s variables, for the mpiexec jobs a benchmark starts.
MPI_ENV = mpi_env()


def portable(path: str | os.PathLike) -> str:
    """A path as a page may quote it: relative to the repository when inside it, else its
    name alone (a page never quotes the machine it was made on)."""
    p = Path(path)
    if not p.is_absolute():
        return str(path)
    try:
        return p.resolve().relative_to(ROOT).as_posix()
    except ValueError:
        return p.name


def portable_command(script: str, argv: list[str]) -> str:
    """``python benchmarks/SCRIPT.py ARGS`` with every absolute path in ARGS made
    :func:`portable` (also inside ``--opt=/abs/path``)."""
    def one(arg: str) -> str:
        key, eq, value = arg.partition("=")
        if eq and key.startswith("-") and value.startswith("/"):
            return f"{key}={portable(value)}"
        return portable(arg) if arg.startswith("/") else arg

    return " ".join(["python", f"benchmarks/{script}", *(shlex.quote(one(a)) for a in argv)])
