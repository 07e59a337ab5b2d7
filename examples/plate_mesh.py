"""Write a gmsh mesh of a plate with two circular holes, and a particle file, reproducibly.

Run: ``mpiexec -n 2 python -m mpi4py examples/plate_mesh.py [DIR]`` (default:
examples/). Rank 0 writes

* ``plate_holes.msh``: an ASCII gmsh 2.2 triangle mesh of the unit square minus the disks
  (0.3, 0.35; 0.12) and (0.68, 0.62; 0.15) (a Delaunay triangulation of a lattice and of
  points on the circles, triangles inside the holes dropped:
  :func:`sphpetsc.geometry.meshes.plate_mesh`), for ``--domain mesh:FILE``;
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

# the mesh another code would have made: sphpetsc.geometry.meshes.plate_mesh triangulates
# a lattice of the square and rings of points on the circles, and drops the triangles
# inside the holes
from sphpetsc.geometry.meshes import write_plate_mesh


def main() -> None:
    from mpi4py import MPI

    import sphpetsc

    comm = MPI.COMM_WORLD
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).resolve().parent
    msh = out / "plate_holes.msh"
    vtu = out / "plate_particles.vtu"
    if comm.rank == 0:  # the files another code would have written
        out.mkdir(parents=True, exist_ok=True)
        write_plate_mesh(msh)  # .msh: ASCII gmsh 2.2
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
