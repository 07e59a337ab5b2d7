"""update_positions on 2 ranks (``tests/pipeline/test_moving.py``): three steps of moved
particles, each solved and compared by id with a fresh assembly on the moved positions
(the partition kept twice, then made again), and bad positions on one rank only."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from mpi4py import MPI
from mpiresult import report

import sphpetsc
import sphpetsc.pipeline.moving as moving

comm = MPI.COMM_WORLD


def move(parts, step: int, frac: float) -> np.ndarray:
    """Interior particles moved by frac·dx in a direction drawn by id, reflected into the
    unit square."""
    pts = parts.points.copy()
    inner = ~parts.boundary
    n = comm.allreduce(int(parts.ids.max()) + 1, op=MPI.MAX)
    th = np.random.default_rng([7, step]).uniform(0, 2 * np.pi, n)[parts.ids[inner]]
    new = pts[inner] + frac * parts.spacing * np.column_stack([np.cos(th), np.sin(th)])
    pts[inner] = 1.0 - np.abs(1.0 - np.abs(new))
    return pts


def gathered(sol) -> dict:
    """u by global id, from every rank."""
    out = {}
    for d in comm.allgather(dict(zip(sol.particles.ids.tolist(), sol.u.tolist()))):
        out.update(d)
    return out


def main() -> None:
    problem = sphpetsc.get_problem("u3")
    res: dict = {"diff": [], "repartitions": [], "reused": [], "errors": []}
    parts = sphpetsc.make_particles(comm, sphpetsc.UnitSquare(), 4000)
    system = sphpetsc.assemble(parts, problem)
    system.solve()
    for step, frac in ((1, 0.1), (2, 0.3), (3, 0.1)):
        if step == 3:
            moving.STRAY_LIMIT = 0.0  # any particle out of its range: partition again
        system.update_positions(move(system.particles, step, frac))
        sol = system.solve()
        fresh = sphpetsc.solve(replace(system.particles,
                                       points=system.particles.points.copy()), problem)
        a, b = gathered(sol), gathered(fresh)
        assert a.keys() == b.keys()
        res["diff"].append(max(abs(a[i] - b[i]) for i in a))
        res["repartitions"].append(sol.meta["repartitions"])
        res["reused"].append(sol.meta["preconditioner_reused"])
    # bad input on one rank only: the same ValueError on both
    pts = system.particles.points.copy()
    if comm.Get_rank() == 1:
        pts[np.flatnonzero(~system.particles.boundary)[0]] = np.nan
    try:
        system.update_positions(pts)
    except ValueError as exc:
        res["errors"].append(str(exc))
    try:
        system.update_positions(system.particles.points[: 5 if comm.Get_rank() == 0 else None])
    except ValueError as exc:
        res["errors"].append(str(exc))
    system.destroy()
    report(comm.Get_rank(), res)


if __name__ == "__main__":
    main()
