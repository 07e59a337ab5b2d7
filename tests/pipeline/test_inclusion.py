"""The k inclusion (issue #19; the page's section "k inclusion"): k = 10 in r < ½ and 1
outside in the unit disk, f = 0, u = x on ∂D, given as an expression with a step. Its
exact solution (flux continuous across r = ½) is u = a x inside, (b + c/r²) x outside.
The flux form's error stays at a few per cent and does not converge (2 ranks, 2,000 to
31,250: lsq 5.2e-2, 3.3e-2, 2.4e-2, 5.1e-2; lsq4p 9.5e-2, 1.6e-1, 3.3e-2, 8.1e-2):
the tests pin that level."""

from __future__ import annotations

import numpy as np
import pytest

import sphpetsc

A, B, C = 8 / 35, 44 / 35, -9 / 35
K_STEP = "1 + 9*step(0.25 - x**2 - y**2)"
EXACT = (f"{A}*x*step(0.25 - x**2 - y**2) + ({B}*x + {C}*x/(x**2 + y**2))"
         "*step(x**2 + y**2 - 0.25)")


def _solve(n, scheme, **problem):
    from mpi4py import MPI

    parts = sphpetsc.make_particles(MPI.COMM_SELF, sphpetsc.Disk(0, 0, 1), n)
    return sphpetsc.solve(parts, sphpetsc.Problem(f="0", g="x", exact=EXACT, **problem),
                          sphpetsc.get_scheme(scheme))


def test_the_exact_solution_and_the_derived_data():
    """The step's derivative (a delta) is dropped: ∇u is the one on each side, and the
    flux k ∂u/∂r is continuous across r = ½ (the interface condition)."""
    p = sphpetsc.Problem(exact=EXACT, k=K_STEP)
    assert p.k_form == "flux"
    eps = 1e-9
    inside, outside = np.array([[0.5 - eps, 0.0]]), np.array([[0.5 + eps, 0.0]])
    assert p.exact_values(inside)[0] == pytest.approx(p.exact_values(outside)[0], abs=1e-8)
    flux_in = p.k_values(inside)[0] * p.exact_gradient(inside)[0, 0]
    flux_out = p.k_values(outside)[0] * p.exact_gradient(outside)[0, 0]
    assert flux_in == pytest.approx(flux_out, rel=1e-7)
    assert np.abs(p.rhs(np.array([[0.2, 0.1], [0.7, -0.3]]))).max() < 1e-12  # f = 0


@pytest.mark.slow
def test_lsq_flux_form():
    # measured (serial, as on 2 ranks): δ 5.15e-2 at 2,000, 3.26e-2 at 5,000
    assert _solve(2000, "lsq", k=K_STEP).delta < 0.15
    assert _solve(5000, "lsq", k=K_STEP).delta < 0.1


@pytest.mark.slow
def test_lsq4p_flux_form():
    # measured 9.5e-2 at 2,000 (19 iterations); the product form with ∇k fitted from a
    # callable k gives 2.07 there (213 iterations; the page)
    assert _solve(2000, "lsq4p", k=K_STEP).delta < 0.3
