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


def write_plate_mesh(path, n: int = 24, holes=((0.3, 0.35, 0.12), (0.68, 0.62, 0.15))) -> Path:
    """A triangle mesh of the unit square with circular holes (cx, cy, r), written with
    meshio (``.msh`` as gmsh 2.2, or any extension meshio knows): a plate full of holes,
    the mesh of ``examples/plate_mesh.py``."""
    import importlib.util

    import meshio

    spec = importlib.util.spec_from_file_location("plate_mesh",
                                                  ROOT / "examples" / "plate_mesh.py")
    example = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(example)
    path = Path(path)
    fmt = "gmsh22" if path.suffix == ".msh" else None
    meshio.write(path, example.plate_mesh(n, holes), file_format=fmt,
                 **({"binary": False} if fmt else {}))
    return path


def descendants(pid: int) -> list[int]:
    """All processes below ``pid`` (from /proc): the ranks under an mpiexec."""
    by_parent: dict[int, list[int]] = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                ppid = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            by_parent.setdefault(ppid, []).append(int(d.name))
    out, todo = [], [pid]
    while todo:
        kids = by_parent.get(todo.pop(), [])
        out += kids
        todo += kids
    return out
