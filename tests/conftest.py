"""Shared test helpers: running code under mpiexec in a subprocess, bounded in time.

MPI code lives in real scripts, ``tests/mpi/NAME.py`` (ruff reads them like any module):
:func:`run_mpi_script` runs one on K ranks with arguments, :func:`run_mpi_json` returns what
each rank reported (``tests/mpi/mpiresult.py``). No MPI code is written as a string.

The ``mpi`` marker is exact, both ways, and enforced here: every ``mpiexec`` started while a
test (or one of its fixtures) runs goes through a logging shim put first on the PATH, and a
test that starts mpiexec without ``@pytest.mark.mpi``, or carries the marker but never
starts (or uses, see :func:`note_mpiexec`) an mpiexec job, fails. So ``-m "not mpi"`` runs
exactly the in-process tests, and runs them with no mpiexec on the PATH at all.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

from sphpetsc.studies.processes import shell_exports

#: tests/mpi holds the scripts the MPI tests run under mpiexec (run_mpi_script): pytest
#: neither collects nor imports them (--doctest-modules would import every .py). Not a
#: conftest.py of their own: a second module named conftest would shadow this one for
#: every ``from conftest import ...``.
collect_ignore = ["mpi"]

ROOT = Path(__file__).resolve().parents[1]
#: The MPI scripts the tests run (:func:`run_mpi_script`).
MPI_SCRIPTS = Path(__file__).resolve().parent / "mpi"


#: ``scripts/mpienv``'s variables, for every mpiexec a test starts.
MPI_ENV = shell_exports(ROOT / "scripts" / "mpienv")


# --------------------------------------------------------------------------------------------
# the mpi marker, enforced

#: The real mpiexec (None: not on the PATH; then no shim, and an MPI test fails clearly).
_REAL_MPIEXEC = shutil.which("mpiexec")
_LOG_VAR, _TAG_VAR = "SPHPETSC_TEST_MPI_LOG", "SPHPETSC_TEST_MPI_TAG"
_state: dict = {"log": None, "item": None, "tags": []}


def pytest_configure(config):
    """Put a shim ``mpiexec`` first on the PATH: it logs who started it, then runs the real
    one (every helper and benchmark finds mpiexec through the PATH)."""
    if _REAL_MPIEXEC is None or _state["log"] is not None:
        return
    shim = Path(tempfile.mkdtemp(prefix="sphpetsc-mpi-shim-"))
    (shim / "mpiexec").write_text(
        "#!/bin/sh\n"
        f'[ -n "${_LOG_VAR}" ] && echo "${{{_TAG_VAR}:-?}}" >> "${_LOG_VAR}"\n'
        f'exec "{_REAL_MPIEXEC}" "$@"\n')
    (shim / "mpiexec").chmod(0o755)
    _state["log"] = shim / "launches.log"
    _state["log"].touch()
    os.environ["PATH"] = f"{shim}{os.pathsep}{os.environ.get('PATH', '')}"
    os.environ[_LOG_VAR] = str(_state["log"])


def _set_tag(tag: str) -> None:
    os.environ[_TAG_VAR] = tag


def note_mpiexec(what: str = "job") -> None:
    """Record that the running test uses an mpiexec job started earlier (a long-lived
    worker), so that it counts as an MPI test."""
    if _state["log"] is not None:
        with open(_state["log"], "a") as f:
            f.write(os.environ.get(_TAG_VAR, "?") + "\n")


def _launches() -> set[str]:
    log = _state["log"]
    return set(log.read_text().split("\n")) if log is not None and log.exists() else set()


@pytest.hookimpl(tryfirst=True)
def pytest_runtest_setup(item):
    _state["item"] = item
    _set_tag(f"test:{item.nodeid}")


@pytest.hookimpl(wrapper=True)
def pytest_fixture_setup(fixturedef, request):
    """Launches while a fixture is set up belong to the fixture (a module-scoped fixture
    runs mpiexec once for every test that uses it)."""
    before = os.environ.get(_TAG_VAR, "")
    _set_tag(f"fixture:{fixturedef.baseid}::{fixturedef.argname}")
    try:
        return (yield)
    finally:
        _set_tag(before)


@pytest.hookimpl(wrapper=True)
def pytest_runtest_call(item):
    result = yield  # a test that failed anyway is not judged
    _check_mpi_marker(item)
    return result


def _fixture_tags(item) -> set[str]:
    tags = set()
    for name, defs in getattr(item, "_fixtureinfo", None).name2fixturedefs.items():
        tags |= {f"fixture:{d.baseid}::{name}" for d in defs}
    return tags


def _check_mpi_marker(item) -> None:
    if _state["log"] is None or not str(item.path).startswith(str(Path(__file__).parent)):
        return
    if not hasattr(item, "_fixtureinfo"):  # doctests
        return
    used = _launches() & ({f"test:{item.nodeid}"} | _fixture_tags(item))
    marked = item.get_closest_marker("mpi") is not None
    if used and not marked:
        pytest.fail(f"{item.nodeid} starts mpiexec but is not marked mpi: add "
                    "@pytest.mark.mpi (-m 'not mpi' must run without mpiexec)", pytrace=False)
    if marked and not used:
        pytest.fail(f"{item.nodeid} is marked mpi but starts no mpiexec: drop the marker "
                    "(the marker means 'starts mpiexec')", pytrace=False)


# --------------------------------------------------------------------------------------------
# the property tests' seed

#: ``SPHPETSC_HYPOTHESIS_SEED``: unset, the property tests replay their derandomized quick
#: profile; an integer, or ``date`` (today, YYYYMMDD: a seed that rotates daily), makes them
#: draw new cases from that seed.
SEED_VAR = "SPHPETSC_HYPOTHESIS_SEED"


def hypothesis_seed() -> int | None:
    """The property tests' seed from ``$SPHPETSC_HYPOTHESIS_SEED`` (None: derandomized)."""
    import time

    v = os.environ.get(SEED_VAR, "").strip()
    if not v:
        return None
    if v == "date":
        return int(time.strftime("%Y%m%d", time.gmtime()))
    try:
        return int(v)
    except ValueError:
        raise pytest.UsageError(f"{SEED_VAR} must be an integer or 'date', got {v!r}") from None


def pytest_report_header(config):
    seed = hypothesis_seed()
    if seed is None:
        return f"property tests: the derandomized quick profile (set {SEED_VAR} to explore)"
    return (f"property tests: exploring from seed {seed} ({SEED_VAR}="
            f"{os.environ[SEED_VAR]}); repeat with {SEED_VAR}={seed}")


def run_mpi(n: int, args: list[str], timeout: float = 120, cwd=None,
            check: bool = True) -> subprocess.CompletedProcess:
    """Run ``python ARGS`` on ``n`` ranks under mpiexec, killed after ``timeout`` seconds.

    A hang becomes a test failure (``timeout -k``), never a stuck CI job.
    """
    item = _state["item"]
    if item is not None and item.get_closest_marker("mpi") is None:
        pytest.fail(f"{item.nodeid} calls run_mpi but is not marked mpi", pytrace=False)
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


def run_mpi_script(n: int, name: str, *args, timeout: float = 120, cwd=None,
                   check: bool = True) -> subprocess.CompletedProcess:
    """Run ``tests/mpi/NAME.py ARGS`` on ``n`` ranks (see :func:`run_mpi`), under
    ``python -m mpi4py`` so that a rank that raises aborts the job instead of leaving the
    others waiting in a collective."""
    script = MPI_SCRIPTS / (name if name.endswith(".py") else f"{name}.py")
    if not script.is_file():
        pytest.fail(f"no MPI script {script}", pytrace=False)
    return run_mpi(n, ["-m", "mpi4py", str(script), *map(str, args)], timeout=timeout,
                   cwd=cwd, check=check)


def mpi_results(proc: subprocess.CompletedProcess, n: int) -> list:
    """The ``RESULT <rank> <json>`` lines of a job's stdout, as values in rank order; fails
    the test unless each of the ``n`` ranks reported exactly once."""
    import json
    import re

    got: dict[int, list] = {}
    for m in re.finditer(r"^RESULT (\d+) (.*)$", proc.stdout, flags=re.M):
        got.setdefault(int(m.group(1)), []).append(json.loads(m.group(2)))
    if sorted(got) != list(range(n)) or any(len(v) != 1 for v in got.values()):
        pytest.fail(f"expected one RESULT line from each of {n} ranks:\n{proc.stdout}\n"
                    f"{proc.stderr}", pytrace=False)
    return [got[r][0] for r in range(n)]


def run_mpi_json(n: int, name: str, *args, **kw) -> list:
    """:func:`run_mpi_script`, then each rank's reported value (:func:`mpi_results`)."""
    return mpi_results(run_mpi_script(n, name, *args, **kw), n)
