"""Studies built on the solver: the paper's Table 1, convergence, benchmarks."""

from __future__ import annotations

import importlib

__all__ = ["main"]

_MODULES = {"table1": "table1", "convergence": "convergence", "bench": "bench"}


def main(command: str, comm, argv: list[str], petsc_options: dict | None = None) -> None:
    """Run study ``command`` with its own flags ``argv`` and the solver options of the
    command line (collective)."""
    mod = importlib.import_module(f".{_MODULES[command]}", __name__)
    mod.main(comm, argv, petsc_options)
