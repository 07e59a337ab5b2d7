"""Issue #20: uniform random and clustered particles in the cube converge with the default
rows of the product's stencil, with the particle-set issue's neighbourhood rule carried to
3D (the local h, the Lebesgue refit and the widening of poor rows;
:data:`~sphpetsc.discretisation.schemes.PRESETS_3D`, docs/results/three_d/disorder.md).

GMRES + BoomerAMG through the library on one rank, and the same matrix by LU."""

import pytest

from sphpetsc.discretisation.schemes import get_scheme
from sphpetsc.geometry.specs import domain_from_spec
from sphpetsc.particles.sets3d import particle_set3d
from sphpetsc.problems.expressions import problem_from_strings

pytest.importorskip("petsc4py")

_EXACT = "exp(x)*sin(y)*cos(z) + x*y*z"
_LU = {"ksp_type": "preonly", "pc_type": "lu"}


def _run(kind: str, n: int) -> dict:
    from mpi4py import MPI

    import sphpetsc

    dom = domain_from_spec("box:0,0,0,1,1,1")
    parts = sphpetsc.from_arrays(dom, particle_set3d(kind, dom, n, seed=0),
                                 comm=MPI.COMM_SELF)
    system = sphpetsc.assemble(parts, problem_from_strings(exact=_EXACT), get_scheme())
    with system:
        meta = system.to_dict()
        sol = system.solve()
        lu = system.solve(petsc_options=_LU)
        return {"iterations": sol.iterations, "delta": sol.delta, "delta_lu": lu.delta,
                "nnz_per_row": meta["nonzeros"] / system.A.getSize()[0],
                "poor_rows": meta.get("poor_rows")}


def test_the_3d_default_takes_the_local_h():
    s = get_scheme().in_dimension(3)
    assert s.smoothing == "local" and s.neighbours == 85 and s.lebesgue == 20.0


@pytest.mark.parametrize("kind", ["random", "clustered"])
def test_disordered_cube_converges_with_the_default(kind):
    r = _run(kind, 3000)
    # measured (local h): random 23 iterations, δ 2.69e-7, 77 nonzeros per row;
    # clustered 44, 5.7e-7, 145 (the global h: 42, 5.8e-7 and 176 nonzeros per row)
    assert r["iterations"] <= (35 if kind == "random" else 60), r
    assert r["delta"] <= 1.01 * r["delta_lu"] + 1e-12 and r["delta"] < 1e-6, r
    assert r["nnz_per_row"] < (90 if kind == "random" else 160), r
