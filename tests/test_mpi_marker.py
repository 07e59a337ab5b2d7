"""The ``mpi`` marker is enforced (tests/conftest.py): a test that starts mpiexec must carry
it, a test that carries it must start mpiexec, and ``-m "not mpi"`` needs no mpiexec.

Each case runs pytest in a subprocess on a small test file, with a fake ``mpiexec`` (a shell
script that exits 0) or none at all on the PATH, so these tests start no real MPI job.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

pytest_plugins = ["pytester"]

HERE = Path(__file__).resolve().parent

TESTS = '''
import subprocess
import pytest

def test_unmarked_starts_mpiexec():
    subprocess.run(["mpiexec", "-n", "1", "true"], check=True)

@pytest.mark.mpi
def test_marked_starts_nothing():
    pass

@pytest.mark.mpi
def test_marked_starts_mpiexec():
    subprocess.run(["mpiexec", "-n", "1", "true"], check=True)

def test_unmarked_in_process():
    assert 1 + 1 == 2
'''


def _path_without_mpiexec(tmp: Path) -> str:
    """The PATH with every directory holding an ``mpiexec`` replaced by a copy of it
    (symlinks) without mpiexec/mpirun/orterun."""
    out = []
    for i, d in enumerate(os.environ["PATH"].split(os.pathsep)):
        if not d or not (Path(d) / "mpiexec").exists():
            out.append(d)
            continue
        clean = tmp / f"bin{i}"
        clean.mkdir()
        for f in Path(d).iterdir():
            if not f.name.startswith(("mpiexec", "mpirun", "orterun")):
                (clean / f.name).symlink_to(f)
        out.append(str(clean))
    return os.pathsep.join(out)


@pytest.fixture
def inner(pytester, monkeypatch):
    # the copy runs from a temporary folder: its ROOT (scripts/mpienv) stays this checkout
    text = (HERE / "conftest.py").read_text()
    line = "ROOT = Path(__file__).resolve().parents[1]"
    assert line in text
    pytester.makeconftest(text.replace(line, f"ROOT = Path({str(HERE.parent)!r})"))
    pytester.makeini("[pytest]\nmarkers =\n    mpi: starts mpiexec\n")
    pytester.makepyfile(test_inner=TESTS)
    for var in ("SPHPETSC_TEST_MPI_LOG", "SPHPETSC_TEST_MPI_TAG"):
        monkeypatch.delenv(var, raising=False)
    return pytester


def test_marker_is_enforced_both_ways(inner, monkeypatch, tmp_path):
    fake = tmp_path / "fake"
    fake.mkdir()
    (fake / "mpiexec").write_text("#!/bin/sh\nexit 0\n")
    (fake / "mpiexec").chmod(0o755)
    monkeypatch.setenv("PATH", f"{fake}{os.pathsep}{_path_without_mpiexec(tmp_path)}")
    res = inner.runpytest_subprocess("-q", "-p", "no:cacheprovider")
    res.assert_outcomes(passed=2, failed=2)
    out = res.stdout.str()
    assert "test_unmarked_starts_mpiexec starts mpiexec but is not marked mpi" in out
    assert "test_marked_starts_nothing is marked mpi but starts no mpiexec" in out


def test_not_mpi_runs_without_any_mpiexec_on_the_path(inner, monkeypatch, tmp_path):
    monkeypatch.setenv("PATH", _path_without_mpiexec(tmp_path))
    res = inner.runpytest_subprocess("-q", "-p", "no:cacheprovider", "-m", "not mpi")
    # the unmarked test that needs mpiexec fails (not found); the in-process one passes
    res.assert_outcomes(passed=1, failed=1, deselected=2)
    assert "FileNotFoundError" in res.stdout.str()
