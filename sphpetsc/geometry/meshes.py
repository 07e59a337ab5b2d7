"""Triangle meshes of a plate with circular holes: a geometry file to try ``mesh:FILE`` on.

A mesh file is how another code hands its geometry over (:mod:`sphpetsc.geometry.readers`
reads its boundary loops). :func:`plate_mesh` makes one without a mesher: the unit square
minus disks, as a Delaunay triangulation of a lattice and of points on the circles, the
triangles inside the holes dropped; :func:`write_plate_mesh` writes it with meshio.
``examples/plate_mesh.py`` and the tests of the mesh readers use it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["PLATE_HOLES", "plate_mesh", "write_plate_mesh"]

#: The example's two holes, (cx, cy, r) each.
PLATE_HOLES = ((0.3, 0.35, 0.12), (0.68, 0.62, 0.15))


def plate_mesh(n: int = 40, holes=PLATE_HOLES):
    """The plate (unit square minus the disks ``holes``) as a triangle mesh.

    Parameters
    ----------
    n : int
        About this many cells along a side.
    holes : sequence of (cx, cy, r)
        The circular holes, inside the square and apart.

    Returns
    -------
    meshio.Mesh
        Points (z = 0) and one ``triangle`` cell block.
    """
    import meshio
    from scipy.spatial import Delaunay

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


def write_plate_mesh(path, n: int = 40, holes=PLATE_HOLES) -> Path:
    """Write :func:`plate_mesh` to ``path``: ``.msh`` as ASCII gmsh 2.2 (what gmsh users
    pass around), any other extension as meshio writes it.

    Returns
    -------
    Path
        ``path``.
    """
    import meshio

    path = Path(path)
    fmt = "gmsh22" if path.suffix == ".msh" else None
    meshio.write(path, plate_mesh(n, holes), file_format=fmt,
                 **({"binary": False} if fmt else {}))
    return path
