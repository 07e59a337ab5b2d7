"""A discretisation whose rows claim ten times the reach at every call: the halo radius
never settles, and assemble must fail on every rank with the same error
(``tests/test_public_paths.py``)."""

from __future__ import annotations

from mpi4py import MPI
from mpiresult import report

import sphpetsc


class Greedy:
    """p1fem's rows, but each call claims ten times the reach of the last one."""

    name = "greedy"

    def __init__(self):
        self.inner, self.calls = sphpetsc.get_method("p1fem"), 0

    def local_rows(self, *args):
        rows = self.inner.local_rows(*args)
        self.calls += 1
        rows.reach[:] = 10.0 ** self.calls
        return rows


def main() -> None:
    comm = MPI.COMM_WORLD
    parts = sphpetsc.make_particles(comm, sphpetsc.UnitSquare(), 200, layout="grid")
    try:
        sphpetsc.assemble(parts, sphpetsc.get_problem("u1"), Greedy())
    except RuntimeError as exc:
        report(comm.rank, [type(exc).__name__, str(exc)])
    else:
        report(comm.rank, None)


if __name__ == "__main__":
    main()
