"""Convergence of the serial solve (numpy/scipy, unit square, h = 2·dx, shrink rule).

Measured with this code (δ = max error / max |u|, interior particles, seed 0):

lsq preset (7-point rule, cubic from 20 neighbours)
    layout   N        δ2         δ3         δ4
    halton   1600     6.039e-04  2.638e-03  2.038e-05
    halton   6400     1.381e-04  5.416e-04  5.004e-06
    halton   25600    3.698e-05  1.374e-04  1.256e-06
    grid     1600     1.125e-03  1.758e-03  1.473e-05
    grid     6400     2.971e-04  4.276e-04  3.930e-06
    grid     25600    7.580e-05  1.060e-04  1.004e-06
    jitter   1600     7.367e-04  1.639e-03  1.169e-05
    jitter   6400     1.932e-04  3.787e-04  3.194e-06
    jitter   25600    4.961e-05  8.930e-05  8.317e-07
  observed orders on halton: 1600→6400: 2.13 / 2.28 / 2.03; 6400→25600: 1.90 / 1.98 / 1.99
  (seed 1, 1600→6400: 1.92 / 2.02 / 2.02; seed 2: 1.92 / 2.11 / 1.83)

robust preset (21-point rule, Delaunay triangle): bounded, but no convergence (plateau)
    jitter   1600     9.971e-02  1.608e-01  1.858e-02
    jitter   6400     1.028e-01  1.625e-01  1.844e-02
    halton   1600     1.282e-01  2.035e-01  2.429e-02
    halton   6400     1.301e-01  2.080e-01  2.328e-02
"""

from __future__ import annotations

import numpy as np
import pytest

from sphpetsc import UnitSquare, generate, get_problem, get_scheme, solve_serial

DOM = UnitSquare()
PROBLEMS = ("u2", "u3", "u4")


def _deltas(scheme: str, layout: str, n: int, seed: int = 0) -> dict[str, float]:
    p = generate(DOM, n, layout, seed=seed)
    sch = get_scheme(scheme)
    return {u: solve_serial(p, get_problem(u), sch).delta for u in PROBLEMS}


@pytest.fixture(scope="module")
def lsq_halton():
    return {n: _deltas("lsq", "halton", n) for n in (1600, 6400)}


@pytest.mark.slow
@pytest.mark.parametrize("name", PROBLEMS)
def test_lsq_second_order_on_halton(lsq_halton, name):
    d1, d2 = lsq_halton[1600][name], lsq_halton[6400][name]
    order = np.log(d1 / d2) / np.log(np.sqrt(6400 / 1600))
    assert order >= 1.8, (name, d1, d2, order)
    assert order <= 3.0, (name, d1, d2, order)  # not suspiciously fast either
    # and the level itself (measured 1.4e-4 / 5.4e-4 / 5.0e-6 at 6400)
    assert d2 < {"u2": 5e-4, "u3": 2e-3, "u4": 2e-5}[name]


@pytest.mark.parametrize("layout", ["jitter", "halton"])
@pytest.mark.parametrize("n", [1600, 6400])
def test_robust_does_not_blow_up(layout, n):
    d = _deltas("robust", layout, n)
    # measured on jitter / Halton at 1600 and 6400: u2 0.10-0.13, u3 0.16-0.21, u4 0.018-0.023;
    # each bound is about 3x the largest
    bound = {"u2": 0.4, "u3": 0.6, "u4": 0.07}
    for name, val in d.items():
        assert np.isfinite(val)
        assert val < bound[name], (name, val)
    # the linear rules plateau (METHOD.md): errors of order 1e-2..1e-1, not round-off
    assert d["u3"] > 1e-2
