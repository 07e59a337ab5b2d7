"""What the benchmark scripts share: the results folder, the MPI environment, portable paths.

A benchmark runs as ``python benchmarks/NAME.py``, so this folder is first on its
``sys.path`` and ``from shared import ...`` finds this module without any path set-up.
Helpers that tests use as well live in the package (``sphpetsc.studies.particle_sets``).
"""

from __future__ import annotations

import atexit
import os
import re
import shlex
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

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


def library_commit() -> str:
    """The library's commit, as a results page records it: the short hash, with ``+`` when
    the package's files differ from it (the run measured uncommitted code)."""
    def git(*a: str) -> str:
        return subprocess.run(["git", "-C", str(ROOT), *a], capture_output=True,
                              text=True).stdout.strip()

    rev = git("rev-parse", "--short", "HEAD") or "unknown"
    return rev + ("+" if git("status", "--porcelain", "--", "sphpetsc") else "")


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


def order(a: dict, b: dict, key: str = "delta", dim: int = 2) -> float | None:
    """The observed order between two measurements (dicts with ``n`` and ``key``), in
    dx ∝ N^(−1/dim): dim·log(δ_a/δ_b)/log(N_b/N_a); None if either value is missing."""
    if not (a.get(key) and b.get(key)):
        return None
    return float(-dim * np.log(b[key] / a[key]) / np.log(b["n"] / a["n"]))


def fitted_order(rows: list[dict], key: str = "delta", dim: int = 2) -> float | None:
    """The order over every count: the least-squares slope of log δ against log N^(−1/dim)
    (rows without ``key`` left out; None below two)."""
    rs = [r for r in rows if r.get(key)]
    if len(rs) < 2:
        return None
    x = -np.log([r["n"] for r in rs]) / dim
    return float(np.polyfit(x, np.log([r[key] for r in rs]), 1)[0])


def export_library(rev: str, dest: Path, *, package: str = "sphpetsc",
                   files_from: str | None = None, files: tuple[str, ...] = (),
                   patches: tuple[str, ...] = ()) -> Path:
    """The library at git revision ``rev`` as the package ``package`` in the new folder
    ``dest``; returns ``dest`` (put it first on ``sys.path`` or ``PYTHONPATH``).

    ``files`` are taken from revision ``files_from`` instead, then ``patches`` are applied
    (``patch -p1``). A ``package`` other than ``sphpetsc`` renames the copy and rewrites
    its own absolute imports, so an older library loads in the same process as this one
    (the benchmarks' ``--before``). The .pyc files are compiled; the numba cache starts
    empty beside the copy's sources.
    """
    dest.mkdir(parents=True)
    archive = subprocess.run(["git", "archive", rev, "sphpetsc"], cwd=ROOT, check=True,
                             capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(dest)], input=archive, check=True)
    for f in files if files_from else ():
        text = subprocess.run(["git", "show", f"{files_from}:{f}"], cwd=ROOT, check=True,
                              capture_output=True).stdout
        (dest / f).write_bytes(text)
    for p in patches:
        subprocess.run(["patch", "-s", "-p1", "-i", str(Path(p).resolve())], cwd=dest,
                       check=True)
    if package != "sphpetsc":
        (dest / "sphpetsc").rename(dest / package)
        word = re.compile(r"\bsphpetsc\b")
        for src in (dest / package).rglob("*.py"):
            src.write_text(word.sub(package, src.read_text()))
    subprocess.run([sys.executable, "-m", "compileall", "-q", str(dest / package)],
                   check=True)
    return dest


def before_library(spec: str, package: str = "sphpetsc_before") -> str:
    """The folder that holds the older library a ``--before SPEC`` names: SPEC itself when
    it is a folder that has ``package`` in it, else the git revision SPEC exported there
    by :func:`export_library` (into a temporary folder removed when the process ends)."""
    if (Path(spec) / package).is_dir():
        return spec
    if Path(spec).exists():
        raise SystemExit(f"--before {spec}: that folder has no package {package!r}; give a "
                         f"git revision (e.g. HEAD~3) or a folder that holds {package}/")
    probe = subprocess.run(["git", "rev-parse", "--verify", "--quiet", f"{spec}^{{commit}}"],
                           cwd=ROOT, capture_output=True, text=True)
    if probe.returncode:
        raise SystemExit(f"--before {spec}: neither a folder nor a git revision of this "
                         "repository; give a commit (e.g. HEAD~3) or a folder")
    tmp = Path(tempfile.mkdtemp(prefix="sphpetsc-before-"))
    atexit.register(shutil.rmtree, tmp, True)
    return str(export_library(spec, tmp / "lib", package=package))
