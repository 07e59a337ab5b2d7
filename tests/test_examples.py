"""Scripts double as tests: the README's library example runs under mpiexec."""

import re

import pytest
from conftest import ROOT, run_mpi

from sphpetsc.output import read_solution


@pytest.mark.mpi
def test_library_example(tmp_path):
    proc = run_mpi(2, [str(ROOT / "scripts" / "example_library.py"), str(tmp_path) + "/"],
                   timeout=120)
    m = re.search(r"delta (\S+) iterations (\d+) output (\S+)", proc.stdout)
    assert m, proc.stdout
    delta = float(m.group(1))
    assert delta < 1e-4  # a harmonic function, cubic least squares at 20,000 particles
    pts, data = read_solution(m.group(3))
    assert len(pts) > 20_000
    assert pts[:, 0].max() == pytest.approx(2.0)  # the 2 × 1 rectangle
    assert set(data["rank"]) == {0, 1}
