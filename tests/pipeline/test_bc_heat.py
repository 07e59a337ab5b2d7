"""examples/heat.py with a g that does not separate in t (``--case mixed``: g = e^(−2t)
sin x sin y + e^(−t) cos y + xy): the boundary part of b from the lifting of g every step
(issue #19)."""

from __future__ import annotations

import re

import pytest
from conftest import ROOT, run_mpi


@pytest.mark.slow
@pytest.mark.mpi
def test_heat_with_a_time_dependent_g_that_does_not_separate(tmp_path):
    proc = run_mpi(2, ["-m", "mpi4py", str(ROOT / "examples" / "heat.py"), "--case", "mixed",
                       "--particles", "3000", "--steps", "10"], timeout=240, cwd=tmp_path)
    check = re.search(r"^case mixed b_g check (\S+)$", proc.stdout, flags=re.M)
    last = re.search(r"^heat: error (\S+) step/solve (\S+)$", proc.stdout, flags=re.M)
    assert check and last, proc.stdout
    # measured 1.24e-9 (4.3e-12 at 20,000): the lifting's truncation error at t = 0
    assert float(check[1]) < 4e-9
    # measured 2.90e-5 (the separable case: 4.04e-5; 20,000 and 50 steps: 1.16e-6)
    assert float(last[1]) < 9e-5
