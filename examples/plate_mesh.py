"""Write a gmsh mesh of a plate with two circular holes, and a particle file, reproducibly.

Run: ``mpiexec -n 2 python -m mpi4py examples/plate_mesh.py [DIR]`` (default:
examples/). Rank 0 writes

* ``plate_holes.msh``: an ASCII gmsh 2.2 triangle mesh of the unit square minus the disks
  (0.3, 0.35; 0.12) and (0.68, 0.62; 0.15) (a Delaunay triangulation of a lattice and of
  points on the circles, triangles inside the holes dropped), for ``--domain mesh:FILE``;
* ``plate_particles.vtu``: 20,000 Halton particles in that domain with a ``boundary``
  point field (1 on ∂D), for ``--particles-file FILE`` (binary VTU: not committed);

then every rank reads ∂D from the mesh and its share of the particles from the point file
and solves u = sin 3x cos 2y + x² on them. The same from the command line, on 2 ranks::

    scripts/run --domain mesh:examples/plate_holes.msh --exact "sin(3*x)*cos(2*y) + x**2" \\
        --particles 40000
    scripts/run --domain mesh:examples/plate_holes.msh \\
        --particles-file examples/plate_particles.vtu --exact "sin(3*x)*cos(2*y) + x**2"
"""

from __future__ import annotations

import sys
from pathlib import Path

import meshio
import numpy as np
from scipy.spatial import Delaunay

HOLES = ((0.3, 0.35, 0.12), (0.68, 0.62, 0.15))


def plate_mesh(n: int = 40, holes=HOLES) -> meshio.Mesh:
    """The plate (unit square minus the disks ``holes``, (cx, cy, r) each) as a triangle
    mesh with about n cells along a side."""
    t = np.linspace(0.0, 1.0, n + 1)
    x, y = np.meshgrid(t, t)
    pts = np.column_stack([x.ravel(), y.ravel()])
    for cx, cy, r in holes:  # drop lattice points in and near the hole, ring it
        pts = pts[np.hypot(pts[:, 0] - cx, pts[:, 1] - cy) > r + 0.5 / n]
        m = max(12, int(2 * np.pi * r * n * 1.2))
        a = 2 * np.pi * np.arange(m) / m
        pts = np.vstack([pts, np.column_stack([cx + r * np.cos(a), cy + r * np.sin(a)])])
    tri = Delaunay(pts).simplices
    c = pts[tri].mean(axis=1)
    keep = np.ones(len(tri), dtype=bool)
    for cx, cy, r in holes:
        keep &= np.hypot(c[:, 0] - cx, c[:, 1] - cy) > r
    return meshio.Mesh(np.column_stack([pts, np.zeros(len(pts))]), [("triangle", tri[keep])])


def main() -> None:
    from mpi4py import MPI

    import sphpetsc

    comm = MPI.COMM_WORLD
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).resolve().parent
    msh = out / "plate_holes.msh"
    vtu = out / "plate_particles.vtu"
    if comm.rank == 0:  # the files another code would have written
        out.mkdir(parents=True, exist_ok=True)
        meshio.write(msh, plate_mesh(), file_format="gmsh22", binary=False)
        dom = sphpetsc.read_mesh_geometry(str(msh))
        p = sphpetsc.generate(dom, 20000, "halton", seed=5)
        pts = np.column_stack([p.points, np.zeros(len(p))])
        meshio.write(vtu, meshio.Mesh(pts, [("vertex", np.arange(len(p))[:, None])],
                                      point_data={"boundary": p.boundary.astype(np.int32)}))
    comm.Barrier()
    # the user's side: ∂D from the mesh, the particles (and their boundary flag) from the
    # point file, each rank reading its share
    dom = sphpetsc.read_mesh_geometry(str(msh))
    parts = sphpetsc.read_particles(str(vtu), domain=dom, comm=comm)
    u = "sin(3*x)*cos(2*y) + x**2"
    sol = sphpetsc.solve(parts, sphpetsc.problem_from_strings(exact=u))
    if comm.rank == 0:
        print(f"loops {len(dom.loops)}")
        print(f"particles {parts.n_interior}")
        print(f"delta {sol.delta:.3e}")
        print(f"iterations {sol.iterations}")


if __name__ == "__main__":
    main()
