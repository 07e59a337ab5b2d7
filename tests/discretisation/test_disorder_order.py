"""Issue #17: the default's order of accuracy on uniform random particles, at small counts.

The quick form of ``benchmarks/disorder_orders.py`` (docs/results/particle_sets/orders.md,
5,000 → 20,000 → 80,000 on 2 ranks): uniform random interior points
(:func:`~sphpetsc.studies.particle_sets.particle_set`) handed to ``from_arrays`` as a
user's own points, the default scheme's rows and its GMRES + BoomerAMG, one rank, u3 and
the page's manufactured solution, 1,000 → 4,000, seeds 1-3. δ is the solution's (the max
relative error over interior particles); the order is 2·log(δ₁/δ₂)/log(N₂/N₁).

Measured (serial, as 2 ranks give to every digit shown): orders 3.81-5.95 over seeds 1-6
and both solutions (lowest: u3, seed 1, δ 2.38e-4 → 1.70e-5), 17-23 iterations. The same
rows with a cubic fit (``degree=3``) give orders 1.97-2.30; the old neighbourhood (30
neighbours, the global h) 3.39-5.56, but 28-109 iterations.
"""

import math

import pytest

from sphpetsc.studies.particle_sets import particle_set

pytest.importorskip("petsc4py")

#: The page's manufactured solution (``benchmarks/disorder_orders.py``'s ``EXACT``).
EXACT = "sin(3*x)*cos(2*y) + x**2"
COUNTS = (1000, 4000)
SEEDS = (1, 2, 3)
#: The issue's order target (at 5,000 → 80,000), asserted here at 1,000 → 4,000.
ORDER = 3.3


def _series(solution: str, seed: int, **overrides) -> list[dict]:
    from mpi4py import MPI

    import sphpetsc

    dom = sphpetsc.UnitSquare()
    problem = (sphpetsc.get_problem("u3") if solution == "u3"
               else sphpetsc.problem_from_strings(exact=solution))
    out = []
    for n in COUNTS:
        parts = sphpetsc.from_arrays(dom, particle_set("random", dom, n, seed),
                                     comm=MPI.COMM_SELF)
        with sphpetsc.assemble(parts, problem, sphpetsc.get_scheme(**overrides)) as system:
            sol = system.solve()
            out.append({"n": n, "delta": sol.delta, "iterations": sol.iterations})
    return out


def _order(rows: list[dict]) -> float:
    a, b = rows
    return 2 * math.log(a["delta"] / b["delta"]) / math.log(b["n"] / a["n"])


@pytest.fixture(scope="module")
def measured() -> dict:
    return {(u, seed): _series(u, seed) for u in ("u3", EXACT) for seed in SEEDS}


def test_the_default_keeps_its_order_on_uniform_random_particles(measured):
    orders = {k: round(_order(rows), 2) for k, rows in measured.items()}
    assert min(orders.values()) >= ORDER, orders


def test_the_default_solves_uniform_random_particles_in_few_iterations(measured):
    # 17-23 measured; the old neighbourhood (k = 30, global h) took 28-109
    its = {k: [r["iterations"] for r in rows] for k, rows in measured.items()}
    assert max(max(v) for v in its.values()) <= 27, its


def test_a_cubic_fit_fails_the_order():
    # the assertion above can fail: the default's rows with a degree-3 fit lose the order
    assert _order(_series("u3", 1, degree=3)) < 2.5
