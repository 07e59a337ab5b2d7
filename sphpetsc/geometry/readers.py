"""Geometry and particles from files.

Geometry:

* :func:`read_mesh_geometry`: any 2D mesh meshio reads (gmsh ``.msh``, ``.vtu``, ``.vtk``,
  ``.obj``, …). ∂D is the set of edges that belong to exactly one 2D cell (if the file has
  no 2D cells: its line cells), chained into loops; the loop of largest area is the outer
  loop, the others are holes.
* :func:`read_polygon_file`: a text/CSV file of ``x y`` (or ``x,y``) per line, a blank
  line between loops, ``#`` comments; the loop of largest area is the outer one.

Particle files are read by :func:`sphpetsc.particles.files.read_particles` (particles are
made from a geometry, not the other way round).

Boundary tags: a polygon file names a loop's tag with a ``# name`` line before it; a mesh's
boundary edges take the gmsh physical names of its line elements (meshio's
``cell_data['gmsh:physical']`` and ``field_data``), other edges their loop's name (``outer``,
``hole1``, …).

Every problem with a file is one ``ValueError`` line that starts with the file name.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np

from sphpetsc.geometry.polygon import Polygon, signed_area
from sphpetsc.geometry.protocol import ALL

__all__ = ["file_error", "planar_points", "read_mesh", "read_mesh_geometry",
           "read_polygon_file"]

#: 2D cell types and how many of their first nodes are the corners (in cyclic order).
_CELL_CORNERS = {"triangle": 3, "triangle6": 3, "triangle7": 3, "quad": 4, "quad8": 4,
                 "quad9": 4}
_LINE_CELLS = ("line", "line3")
_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_.\-]*")  # a loop's tag in a polygon file


def file_error(path, why: str) -> ValueError:
    """The one-line error ``FILE: why`` of every reader."""
    return ValueError(f"{os.fspath(path)}: {why}")


def read_mesh(path):
    """The meshio mesh of a file, or one :func:`file_error` line saying why not."""
    import meshio

    p = Path(path)
    if not p.is_file():
        raise file_error(path, "no such file")
    try:
        return meshio.read(p)
    except (Exception, SystemExit) as exc:  # meshio raises many types, even SystemExit
        msg = ("meshio could not parse it" if isinstance(exc, SystemExit) or not str(exc).strip()
               else str(exc).strip().splitlines()[0])
        raise file_error(path, f"cannot be read as a mesh ({msg}); use a format meshio reads "
                          "(.msh, .vtu, .vtk, .obj, …)") from None


def planar_points(path, pts: np.ndarray) -> np.ndarray:
    """The (x, y) columns, after checking that z (if any) is constant."""
    pts = np.asarray(pts, dtype=float)
    if pts.ndim != 2 or pts.shape[1] < 2:
        raise file_error(path, f"points have shape {pts.shape}; (n, 2) or (n, 3) is needed")
    if not np.all(np.isfinite(pts)):
        raise file_error(path, "points contain NaN or infinite coordinates")
    if pts.shape[1] > 2 and len(pts):
        z = pts[:, 2]
        span = float(np.ptp(pts[:, :2], axis=0).max()) if len(pts) > 1 else 1.0
        if np.ptp(z) > 1e-9 * max(span, 1e-300):
            raise file_error(path, f"is not planar (z runs from {z.min():.6g} to {z.max():.6g}); "
                              "a 2D mesh in the x-y plane is needed")
    return np.ascontiguousarray(pts[:, :2])


def _boundary_edges(path, mesh) -> np.ndarray:
    """Edges (k, 2) of node indices on ∂D: those of exactly one 2D cell, else line cells."""
    edges = []
    for block in mesh.cells:
        k = _CELL_CORNERS.get(block.type)
        if k:
            c = np.asarray(block.data)[:, :k]
            edges.append(np.stack([c, np.roll(c, -1, axis=1)], axis=-1).reshape(-1, 2))
    if edges:
        e = np.sort(np.vstack(edges), axis=1)
        uniq, counts = np.unique(e, axis=0, return_counts=True)
        if np.any(counts > 2):
            raise file_error(path, f"{int(np.sum(counts > 2))} edge(s) belong to more than two "
                              "cells; the mesh is not a 2D manifold")
        return uniq[counts == 1]
    lines = [np.asarray(b.data)[:, [0, -1]] for b in mesh.cells if b.type in _LINE_CELLS]
    if not lines:
        types = sorted({b.type for b in mesh.cells}) or ["none"]
        raise file_error(path, f"has no 2D cells and no line cells (cell types: {', '.join(types)})"
                          "; a 2D mesh or its boundary lines are needed")
    e = np.unique(np.sort(np.vstack(lines), axis=1), axis=0)
    return e[e[:, 0] != e[:, 1]]


def _chain(path, pts: np.ndarray, edges: np.ndarray) -> list[np.ndarray]:
    """Chain boundary edges into closed loops of node indices (into ``pts``)."""
    if len(edges) < 3:
        raise file_error(path, f"its boundary has {len(edges)} edge(s); at least 3 are needed")
    nodes, inv = np.unique(edges, return_inverse=True)
    inv = inv.reshape(-1, 2)
    deg = np.bincount(inv.ravel(), minlength=len(nodes))
    if np.any(deg != 2):
        k = int(np.flatnonzero(deg != 2)[0])
        p = pts[nodes[k]]
        raise file_error(path, f"its boundary is not a set of simple closed loops (the point "
                          f"({p[0]:.6g}, {p[1]:.6g}) has {deg[k]} boundary edges, 2 are needed)")
    # the two neighbours of every boundary node
    nbr = np.full((len(nodes), 2), -1, dtype=np.int64)
    fill = np.zeros(len(nodes), dtype=np.int64)
    for a, b in inv:
        nbr[a, fill[a]] = b
        fill[a] += 1
        nbr[b, fill[b]] = a
        fill[b] += 1
    seen = np.zeros(len(nodes), dtype=bool)
    loops = []
    for start in range(len(nodes)):
        if seen[start]:
            continue
        loop = [start]
        seen[start] = True
        prev, cur = start, nbr[start, 0]
        while cur != start:
            loop.append(cur)
            seen[cur] = True
            nxt = nbr[cur, 0] if nbr[cur, 0] != prev else nbr[cur, 1]
            prev, cur = cur, nxt
        loops.append(nodes[np.array(loop)])
    return loops


def _polygon_from_loops(path, loops: list[np.ndarray], names=None) -> Polygon:
    """The loop of largest area as the outer loop, the others as holes; ``names`` (one
    entry per loop, see :class:`~sphpetsc.geometry.polygon.Polygon`) follow their loops."""
    areas = [abs(signed_area(v)) if len(v) >= 3 else 0.0 for v in loops]
    k = int(np.argmax(areas))
    order = [k] + [i for i in range(len(loops)) if i != k]
    if names is not None:
        names = [names[i] for i in order]
    try:
        return Polygon(loops[k], [loops[i] for i in order[1:]], names=names)
    except ValueError as exc:
        raise file_error(path, str(exc)) from None


def _physical_names(mesh) -> dict[tuple[int, int], str]:
    """Sorted node pair → gmsh physical name of every line cell in a physical group.

    meshio keeps gmsh's physical group of each cell in ``cell_data['gmsh:physical']`` and
    the names in ``field_data`` (name → [id, dimension]); a group without a name is called
    by its number.
    """
    phys = mesh.cell_data.get("gmsh:physical")
    if not phys:
        return {}
    named = {int(v[0]): str(k) for k, v in mesh.field_data.items()
             if len(np.atleast_1d(v)) >= 2 and int(np.atleast_1d(v)[1]) == 1}
    out: dict[tuple[int, int], str] = {}
    for block, ids in zip(mesh.cells, phys):
        if block.type not in _LINE_CELLS:
            continue
        ends = np.sort(np.asarray(block.data)[:, [0, -1]], axis=1)
        for (a, b), pid in zip(ends.tolist(), np.asarray(ids).ravel().tolist()):
            out[(a, b)] = named.get(int(pid), str(int(pid)))
    return out


def read_mesh_geometry(path) -> Polygon:
    """The domain bounded by a 2D mesh file's boundary.

    Parameters
    ----------
    path : str or os.PathLike
        Any mesh meshio reads (gmsh ``.msh``, ``.vtu``, ``.vtk``, ``.obj``, …).

    Returns
    -------
    Polygon
        Outer loop (the loop of largest area) and holes (the other loops); each boundary
        edge tagged with the gmsh physical name of its line element, if it has one
        (``cell_data['gmsh:physical']``, names from ``field_data``, a number for a group
        without a name), else with its loop's name (``outer``, ``hole1``, …).

    Raises
    ------
    ValueError
        ``FILE: why`` for a missing or unreadable file, a mesh that is not planar or not a
        manifold, a boundary that does not form closed loops, or an invalid polygon.
    """
    mesh = read_mesh(path)
    pts = planar_points(path, mesh.points)
    edges = _boundary_edges(path, mesh)
    if len(edges) and edges.max() >= len(pts):
        raise file_error(path, "cells refer to points that do not exist")
    loops = _chain(path, pts, edges)
    phys = _physical_names(mesh)
    names = None
    if phys:
        # an edge in no line group takes its loop's default name (outer, hole1, … by
        # position, as _polygon_from_loops orders the loops: the largest first)
        areas = [abs(signed_area(pts[v])) for v in loops]
        order = sorted(range(len(loops)), key=lambda i: i != int(np.argmax(areas)))
        default = {i: "outer" if j == 0 else f"hole{j}" for j, i in enumerate(order)}
        names = [[phys.get(tuple(sorted((int(a), int(b)))), default[i])
                  for a, b in zip(v, np.roll(v, -1))] for i, v in enumerate(loops)]
    return _polygon_from_loops(path, [pts[v] for v in loops], names)


def read_polygon_file(path) -> Polygon:
    """A polygon from a text file: ``x y`` or ``x,y`` per line, a blank line between loops.

    Lines starting with ``#`` are comments, a first line of names (``x,y``) is a header.
    The loop of largest area is the outer loop; the others are holes. A comment of one
    word (``# inlet``; letters, digits, ``_ - .``) before a loop's first vertex names that
    loop's boundary tag; unnamed loops are ``outer``, ``hole1``, ``hole2``, … .

    Raises
    ------
    ValueError
        ``FILE: why`` (naming the line for a malformed one).
    """
    p = Path(path)
    if not p.is_file():
        raise file_error(path, "no such file")
    try:
        text = p.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise file_error(path, f"cannot be read as text ({type(exc).__name__})") from None
    loops, cur, names, pending, name = [], [], [], None, None
    for num, line in enumerate(text.splitlines(), start=1):
        if line.strip().startswith("#"):
            word = line.strip()[1:].strip()
            if not cur and _NAME.fullmatch(word):
                pending = word  # a "# name" line: the tag of the loop that follows
            continue
        s = line.split("#", 1)[0].strip()
        if not s:
            if cur:
                loops.append(np.array(cur))
                names.append(name)
                cur = []
            continue
        fields = s.replace(",", " ").replace(";", " ").split()
        try:
            vals = [float(v) for v in fields]
        except ValueError:
            vals = []
        if not vals and not loops and not cur and all(f.isidentifier() for f in fields):
            continue  # a header line such as "x,y"
        if len(vals) != 2 or not np.all(np.isfinite(vals)):
            raise file_error(path, f"line {num}: expected two numbers 'x y', got {line.strip()!r}")
        if not cur:
            name, pending = pending, None
        cur.append(vals)
    if cur:
        loops.append(np.array(cur))
        names.append(name)
    if not loops:
        raise file_error(path, "contains no vertices (x y per line, a blank line between loops)")
    if name == ALL or pending == ALL or ALL in names:
        raise file_error(path, f"the loop name {ALL!r} is reserved (it selects every tag)")
    return _polygon_from_loops(path, loops, names if any(names) else None)
