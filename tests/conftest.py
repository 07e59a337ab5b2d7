"""Shared test helpers: running code under mpiexec in a subprocess, bounded in time."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

MPI_ENV = {
    "OMPI_ALLOW_RUN_AS_ROOT": "1",
    "OMPI_ALLOW_RUN_AS_ROOT_CONFIRM": "1",
    "OMPI_MCA_rmaps_base_oversubscribe": "1",
    "OMP_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
}


def run_mpi(n: int, args: list[str], timeout: float = 120, cwd=None,
            check: bool = True) -> subprocess.CompletedProcess:
    """Run ``python ARGS`` on ``n`` ranks under mpiexec, killed after ``timeout`` seconds.

    A hang becomes a test failure (``timeout -k``), never a stuck CI job.
    """
    mpiexec = shutil.which("mpiexec")
    if mpiexec is None:
        pytest.fail("mpiexec not found: run scripts/setup")
    env = {**os.environ, **MPI_ENV}
    cmd = ["timeout", "-k", "5", str(int(timeout)), mpiexec, "-n", str(n),
           "-x", "OMP_NUM_THREADS", sys.executable, *args]
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, cwd=cwd,
                          timeout=timeout + 30)
    if proc.returncode == 124:
        pytest.fail(f"mpiexec -n {n} timed out after {timeout}s:\n{proc.stdout}\n{proc.stderr}")
    if check and proc.returncode != 0:
        pytest.fail(f"mpiexec -n {n} failed (rc {proc.returncode}):\n{proc.stdout}\n{proc.stderr}")
    return proc


def run_mpi_code(n: int, code: str, timeout: float = 120, cwd=None,
                 check: bool = True) -> subprocess.CompletedProcess:
    """Run a snippet of Python on ``n`` ranks (see :func:`run_mpi`)."""
    return run_mpi(n, ["-c", textwrap.dedent(code)], timeout=timeout, cwd=cwd, check=check)
