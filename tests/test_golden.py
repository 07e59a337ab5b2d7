"""The refactor leaves the numbers as they were: each preset's serial solution on small
particle sets, against values recorded before the package moved into subpackages
(tests/data/golden.json, written by ``python tests/test_golden.py --write``).

Every u is compared particle by particle, to 1e-10 relative to max |u|: a change of
neighbour order, of a tie rule or of a constant moves digits far above that.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from sphpetsc import Baseline, Disk, UnitSquare, generate, get_problem, get_scheme, solve_serial

DATA = Path(__file__).resolve().parent / "data" / "golden.json"
PRESETS = ["paper", "robust", "lsq", "lsq4", "lsq6", "lsq4p", "lsq6p", "fd5", "p1fem"]
#: the paper's three-nearest rule and fd5 need a grid (scattered particles make the
#: first singular near ∂D, even on a grid inside the disk; fd5 takes nothing else)
GRID_ONLY = ("paper", "fd5")
CASES = [(s, d, layout) for s in PRESETS for d in ("square", "disk")
         for layout in (("grid",) if s in GRID_ONLY else ("halton", "jitter"))
         if not (s in GRID_ONLY and d == "disk")]


def _solve(scheme: str, domain: str, layout: str) -> np.ndarray:
    dom = UnitSquare() if domain == "square" else Disk()
    parts = generate(dom, 900, layout, seed=3)
    disc = Baseline(scheme) if scheme in ("fd5", "p1fem") else get_scheme(scheme)
    return solve_serial(parts, get_problem("u3"), disc, workers=1).u


def _key(case: tuple[str, str, str]) -> str:
    return "/".join(case)


@pytest.mark.parametrize("case", CASES, ids=_key)
def test_solution_is_unchanged(case):
    want = json.loads(DATA.read_text())[_key(case)]
    u = _solve(*case)
    assert u.shape == (len(want),)
    scale = max(np.abs(want))
    assert np.max(np.abs(u - np.asarray(want))) <= 1e-10 * scale


if __name__ == "__main__" and "--write" in sys.argv:
    DATA.write_text(json.dumps({_key(c): _solve(*c).tolist() for c in CASES}) + "\n")
    print("wrote", DATA.name)
