"""The per-node presets with flux conditions, the linear rules' refusal, and the flux form
of a varying k (issue #19; docs/results/boundary_conditions/boundary_conditions.md):
``lsq4`` carries Neumann rows at its order, ``paper``/``robust`` are refused by one line,
and the per-node ``lsq`` takes a varying k only with a step, in the flux form."""

from __future__ import annotations

import numpy as np
import pytest

import sphpetsc

EXACT = "exp(x)*sin(y) + x*y"
NEUMANN2 = {"left": "neumann", "top": "neumann"}
K = "1 + 0.5*sin(2*x)*cos(y)"


def _delta(domain, n, bc, scheme, **problem):
    from mpi4py import MPI

    parts = sphpetsc.make_particles(MPI.COMM_SELF, domain, n)
    return sphpetsc.solve(parts, sphpetsc.Problem(exact=EXACT, bc=bc, **problem),
                          sphpetsc.get_scheme(scheme)).delta


@pytest.mark.slow
def test_lsq4_neumann_square_order():
    # measured (the page): 1.30e-8 → 2.04e-9, order 4.04 (12,500: 1.98e-10, 5.09)
    d1 = _delta(sphpetsc.UnitSquare(), 2000, NEUMANN2, "lsq4")
    d2 = _delta(sphpetsc.UnitSquare(), 5000, NEUMANN2, "lsq4")
    assert d2 < 6e-9
    assert -2 * np.log(d2 / d1) / np.log(2.5) > 3.5


@pytest.mark.slow
def test_lsq4_all_neumann_disk():
    # measured 1.05e-6 at 2,000 (5,000: 1.07e-7; 12,500: 5.0e-9)
    assert _delta(sphpetsc.Disk(0, 0, 1), 2000, {"all": "neumann"}, "lsq4") < 3e-6


@pytest.mark.parametrize("scheme", ["paper", "robust"])
def test_linear_rules_refuse_flux_conditions(scheme):
    with pytest.raises(ValueError, match=f"scheme {scheme} cannot carry Neumann or Robin "
                                         "rows .* use lsq4p, lsq6p or lsq"):
        _delta(sphpetsc.UnitSquare(), 500, NEUMANN2, scheme)


def test_per_node_schemes_refuse_a_smooth_varying_k():
    """In the flux form lsq measured order 0.63 on this k (8.6e-6 → 4.8e-6 from 2,000 to
    12,500, the page), against 3.64 with k = 1: refused in either form; a k with a step
    it takes in the flux form (tests/pipeline/test_inclusion.py)."""
    for form in (None, "flux"):
        with pytest.raises(ValueError, match=r"a variable k needs one fit per particle .* "
                                             r"or a k with a step in the flux form"):
            _delta(sphpetsc.UnitSquare(), 500, NEUMANN2, "lsq", k=K, k_form=form)


def test_k_form_input():
    assert sphpetsc.Problem(exact="x*y", k="1 + x").k_form == "product"
    assert sphpetsc.Problem(f="0", g="x", k="1 + 9*step(0.25 - x**2 - y**2)").k_form == "flux"
    with pytest.raises(ValueError, match="k_form must be one of product, flux, got 'mean'"):
        sphpetsc.Problem(exact="x*y", k="1 + x", k_form="mean")
    with pytest.raises(ValueError, match="k_form='flux' needs k at any point"):
        sphpetsc.Problem(f="0", g="x", k=np.ones(10), k_form="flux")
