"""Each condition's solve on the ranks this job has (``tests/pipeline/
test_boundary_conditions.py`` runs it on 1, 2 and 3): u and ∇u at every particle by id,
δ and the flux count, for a comparison by id across rank counts."""

from __future__ import annotations

import sys

import numpy as np
from mpi4py import MPI
from mpiresult import report

import sphpetsc
from sphpetsc.geometry.solids import Box

EXACT = "exp(x)*sin(y) + x*y"
EXACT3 = "exp(x)*sin(y)*cos(z) + x*y*z"
#: name → (domain, bc, k, c, exact)
CASES = {
    "square-neumann2": (sphpetsc.UnitSquare(), {"left": "neumann", "top": "neumann"}, None,
                        None, EXACT),
    "disk-all-neumann": (sphpetsc.Disk(), {"all": "neumann"}, None, None, EXACT),
    "annulus-robin": (sphpetsc.Annulus(), {"inner": "robin:2"}, None, None, EXACT),
    "square-k": (sphpetsc.UnitSquare(), {"left": "neumann"}, "1 + 0.5*sin(2*x)*cos(y)",
                 None, EXACT),
    "square-c": (sphpetsc.UnitSquare(), {"left": "robin:1"}, None, "2 + x", EXACT),
    "box-neumann-x0": (Box(), {"x0": "neumann"}, None, None, EXACT3),
}


def main() -> None:
    comm = MPI.COMM_WORLD
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 2000
    out = {}
    for name, (domain, bc, k, c, exact) in CASES.items():
        parts = sphpetsc.make_particles(comm, domain, n)
        problem = sphpetsc.Problem(exact=exact, bc=bc, k=k, c=c)
        sol = sphpetsc.solve(parts, problem)
        grad = sol.gradient()
        # gathered: one rank's long line would interleave with another's on stdout
        parts_ = comm.gather((sol.particles.ids, sol.u, grad), root=0)
        if comm.Get_rank() == 0:
            ids = np.concatenate([p[0] for p in parts_])
            order = np.argsort(ids)
            out[name] = {"ids": ids[order].tolist(),
                         "u": np.concatenate([p[1] for p in parts_])[order].tolist(),
                         "grad": np.vstack([p[2] for p in parts_])[order].tolist(),
                         "delta": sol.delta, "flux": sol.to_dict().get("flux_particles")}
    report(comm.Get_rank(), out if comm.Get_rank() == 0 else {})


if __name__ == "__main__":
    main()
