"""How a script of ``tests/mpi/`` reports to its test: one ``RESULT <rank> <json>`` line per
rank, written in one piece (print's separate pieces of several ranks interleave on
mpiexec's stdout), which ``tests/conftest.py``'s :func:`run_mpi_json` reads back."""

from __future__ import annotations

import json
import sys


def report(rank: int, value) -> None:
    """Write this rank's result line (any JSON value)."""
    sys.stdout.write(f"RESULT {rank} {json.dumps(value)}\n")
    sys.stdout.flush()
