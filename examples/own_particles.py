"""Your own particles, held by rank 0: a plate with two holes, particles another code made.

Rank 0 passes all the arrays and the other ranks empty ones; ``from_arrays`` with ``comm``
agrees on the counts and ids, and the partition inside ``assemble`` spreads the particles
along the curve, so after it no rank holds the whole set. Boundary particles are placed
along every loop of ∂D (outer square and holes) because none are given.

    mpiexec -n 2 python -m mpi4py examples/own_particles.py
"""

import numpy as np
from mpi4py import MPI

import sphpetsc

comm = MPI.COMM_WORLD


def circle(cx: float, cy: float, r: float, n: int = 64) -> np.ndarray:
    a = 2 * np.pi * np.arange(n) / n
    return np.column_stack([cx + r * np.cos(a), cy + r * np.sin(a)])


plate = sphpetsc.Polygon([(0, 0), (2, 0), (2, 1), (0, 1)],
                         holes=[circle(0.5, 0.5, 0.2), circle(1.4, 0.5, 0.25)])
if comm.rank == 0:  # e.g. positions an SPH code wrote: jittered, then kept inside
    rng = np.random.default_rng(7)
    g = np.stack(np.meshgrid(np.linspace(0, 2, 240), np.linspace(0, 1, 120)), -1).reshape(-1, 2)
    pts = g + rng.uniform(-0.002, 0.002, g.shape)
    pts = pts[plate.distance(pts) > 0.002]  # strictly inside, clear of ∂D
else:
    pts = np.empty((0, 2))
parts = sphpetsc.from_arrays(plate, pts, comm=comm)
exact = sphpetsc.Problem(  # u = sin(3x) cos(2y) + x², f = Δu
    f=lambda x, y: -13 * np.sin(3 * x) * np.cos(2 * y) + 2,
    g=lambda x, y: np.sin(3 * x) * np.cos(2 * y) + x**2,
    exact=lambda x, y: np.sin(3 * x) * np.cos(2 * y) + x**2,
    name="sin 3x cos 2y + x²",
)
sol = sphpetsc.solve(parts, exact)
if comm.rank == 0:
    print(f"particles {parts.n_interior}")
    print(f"delta {sol.delta:.3e}")
    print(f"iterations {sol.iterations}")
