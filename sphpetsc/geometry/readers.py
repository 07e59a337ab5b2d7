"""Geometry and particles from files.

Geometry:

* :func:`read_mesh_geometry`: any 2D mesh meshio reads (gmsh ``.msh``, ``.vtu``, ``.vtk``,
  ``.obj``, …). ∂D is the set of edges that belong to exactly one 2D cell (if the file has
  no 2D cells: its line cells), chained into loops; the loop of largest area is the outer
  loop, the others are holes.
* :func:`read_polygon_file`: a text/CSV file of ``x y`` (or ``x,y``) per line, a blank
  line between loops, ``#`` comments; the loop of largest area is the outer one.

Particles: :func:`read_particles` reads points from ``.npy``, ``.csv``/``.txt`` (columns
x, y[, boundary], or those a header names: x, y, z, boundary, dirichlet, value) or any
meshio format (optional ``boundary``, ``dirichlet`` and ``value`` point fields).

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
from typing import Any

import numpy as np

from sphpetsc.geometry.domain import ALL, Domain, Polygon, _signed_area

__all__ = ["COLUMNS", "read_mesh_geometry", "read_particles", "read_polygon_file"]

#: 2D cell types and how many of their first nodes are the corners (in cyclic order).
_CELL_CORNERS = {"triangle": 3, "triangle6": 3, "triangle7": 3, "quad": 4, "quad8": 4,
                 "quad9": 4}
_LINE_CELLS = ("line", "line3")
_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_.\-]*")  # a loop's tag in a polygon file


def _fail(path, why: str) -> ValueError:
    return ValueError(f"{os.fspath(path)}: {why}")


def _read_mesh(path):
    import meshio

    p = Path(path)
    if not p.is_file():
        raise _fail(path, "no such file")
    try:
        return meshio.read(p)
    except (Exception, SystemExit) as exc:  # meshio raises many types, even SystemExit
        msg = ("meshio could not parse it" if isinstance(exc, SystemExit) or not str(exc).strip()
               else str(exc).strip().splitlines()[0])
        raise _fail(path, f"cannot be read as a mesh ({msg}); use a format meshio reads "
                          "(.msh, .vtu, .vtk, .obj, …)") from None


def _planar(path, pts: np.ndarray) -> np.ndarray:
    """The (x, y) columns, after checking that z (if any) is constant."""
    pts = np.asarray(pts, dtype=float)
    if pts.ndim != 2 or pts.shape[1] < 2:
        raise _fail(path, f"points have shape {pts.shape}; (n, 2) or (n, 3) is needed")
    if not np.all(np.isfinite(pts)):
        raise _fail(path, "points contain NaN or infinite coordinates")
    if pts.shape[1] > 2 and len(pts):
        z = pts[:, 2]
        span = float(np.ptp(pts[:, :2], axis=0).max()) if len(pts) > 1 else 1.0
        if np.ptp(z) > 1e-9 * max(span, 1e-300):
            raise _fail(path, f"is not planar (z runs from {z.min():.6g} to {z.max():.6g}); "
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
            raise _fail(path, f"{int(np.sum(counts > 2))} edge(s) belong to more than two "
                              "cells; the mesh is not a 2D manifold")
        return uniq[counts == 1]
    lines = [np.asarray(b.data)[:, [0, -1]] for b in mesh.cells if b.type in _LINE_CELLS]
    if not lines:
        types = sorted({b.type for b in mesh.cells}) or ["none"]
        raise _fail(path, f"has no 2D cells and no line cells (cell types: {', '.join(types)})"
                          "; a 2D mesh or its boundary lines are needed")
    e = np.unique(np.sort(np.vstack(lines), axis=1), axis=0)
    return e[e[:, 0] != e[:, 1]]


def _chain(path, pts: np.ndarray, edges: np.ndarray) -> list[np.ndarray]:
    """Chain boundary edges into closed loops of node indices (into ``pts``)."""
    if len(edges) < 3:
        raise _fail(path, f"its boundary has {len(edges)} edge(s); at least 3 are needed")
    nodes, inv = np.unique(edges, return_inverse=True)
    inv = inv.reshape(-1, 2)
    deg = np.bincount(inv.ravel(), minlength=len(nodes))
    if np.any(deg != 2):
        k = int(np.flatnonzero(deg != 2)[0])
        p = pts[nodes[k]]
        raise _fail(path, f"its boundary is not a set of simple closed loops (the point "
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
    entry per loop, see :class:`~sphpetsc.geometry.domain.Polygon`) follow their loops."""
    areas = [abs(_signed_area(v)) if len(v) >= 3 else 0.0 for v in loops]
    k = int(np.argmax(areas))
    order = [k] + [i for i in range(len(loops)) if i != k]
    if names is not None:
        names = [names[i] for i in order]
    try:
        return Polygon(loops[k], [loops[i] for i in order[1:]], names=names)
    except ValueError as exc:
        raise _fail(path, str(exc)) from None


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
    mesh = _read_mesh(path)
    pts = _planar(path, mesh.points)
    edges = _boundary_edges(path, mesh)
    if len(edges) and edges.max() >= len(pts):
        raise _fail(path, "cells refer to points that do not exist")
    loops = _chain(path, pts, edges)
    phys = _physical_names(mesh)
    names = None
    if phys:
        # an edge in no line group takes its loop's default name (outer, hole1, … by
        # position, as _polygon_from_loops orders the loops: the largest first)
        areas = [abs(_signed_area(pts[v])) for v in loops]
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
        raise _fail(path, "no such file")
    try:
        text = p.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise _fail(path, f"cannot be read as text ({type(exc).__name__})") from None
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
            raise _fail(path, f"line {num}: expected two numbers 'x y', got {line.strip()!r}")
        if not cur:
            name, pending = pending, None
        cur.append(vals)
    if cur:
        loops.append(np.array(cur))
        names.append(name)
    if not loops:
        raise _fail(path, "contains no vertices (x y per line, a blank line between loops)")
    if name == ALL or pending == ALL or ALL in names:
        raise _fail(path, f"the loop name {ALL!r} is reserved (it selects every tag)")
    return _polygon_from_loops(path, loops, names if any(names) else None)


# ---------------------------------------------------------------------------- particles


#: Columns a particle table may name in its header (or a structured .npy in its fields).
COLUMNS = ("x", "y", "z", "boundary", "dirichlet", "value")


def _header_columns(path, names: list[str]) -> tuple[str, ...]:
    """The column names of a header (or structured array), checked."""
    names = [n.strip().lower() for n in names]
    bad = [n for n in names if n not in COLUMNS]
    if bad:
        raise _fail(path, f"unknown column {bad[0]!r} in the header; the columns are "
                          f"{', '.join(COLUMNS)} (x and y needed)")
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise _fail(path, f"the header names column {dup[0]!r} twice")
    if "x" not in names or "y" not in names:
        raise _fail(path, f"the header {', '.join(names)} lacks x or y; the columns are "
                          f"{', '.join(COLUMNS)}")
    return tuple(names)


def _read_table(path) -> tuple[np.ndarray, tuple[str, ...]]:
    """The rows of a .npy or .csv/.txt particle table and the name of each column.

    A header (a first line with letters) or a structured array's field names decide what
    the columns are (:data:`COLUMNS`); without one, 2 columns are x, y and 3 are x, y,
    boundary.
    """
    p = Path(path)
    columns = None
    if p.suffix.lower() == ".npy":
        try:
            arr = np.load(p, mmap_mode="r", allow_pickle=False)
        except Exception as exc:
            raise _fail(path, f"cannot be read as a .npy array ({type(exc).__name__}: "
                              f"{exc})") from None
        arr = np.asarray(arr)
        if arr.dtype.names:  # a structured array with named fields
            columns = _header_columns(path, list(arr.dtype.names))
            arr = np.column_stack([arr[n] for n in arr.dtype.names])
    else:
        with open(p) as fh:
            first = fh.readline()
            data = first  # the first line that is not a comment decides the delimiter
            while data.lstrip().startswith("#"):
                data = fh.readline()
        header = any(c.isalpha() and c not in "eE" for c in first) or "nan" in first.lower()
        delim = "," if "," in data else None
        if header and first.lstrip().startswith("#"):
            # a commented header (numpy's savetxt writes "# x,y"), or just a comment
            words = first.lstrip()[1:].replace(",", " ").lower().split()
            if words and all(w in COLUMNS for w in words):
                columns = _header_columns(path, words)
        elif header:
            columns = _header_columns(path, [f for f in first.replace(",", " ").split() if f])
        try:
            arr = np.loadtxt(p, delimiter=delim, skiprows=1 if header else 0, ndmin=2,
                             comments="#")
        except ValueError as exc:
            raise _fail(path, f"is not a table of numbers x, y[, boundary] ({exc})") from None
    try:
        arr = np.asarray(arr, dtype=float)
    except (TypeError, ValueError):
        raise _fail(path, f"holds {arr.dtype} data; numbers x, y[, boundary] are needed"
                    ) from None
    if columns is None:
        if arr.ndim != 2 or arr.shape[1] not in (2, 3):
            raise _fail(path, f"holds an array of shape {arr.shape}; columns x, y[, boundary] "
                              "are needed (or a header naming the columns "
                              f"{', '.join(COLUMNS)})")
        columns = COLUMNS[:2] + (("boundary",) if arr.shape[1] == 3 else ())
    elif arr.ndim != 2 or arr.shape[1] != len(columns):
        raise _fail(path, f"holds an array of shape {arr.shape}; the header names "
                          f"{len(columns)} columns ({', '.join(columns)})")
    return arr, columns


def _flag_column(path, fl: np.ndarray | None, what: str) -> np.ndarray | None:
    """A 0/1 column (boundary or dirichlet), checked."""
    if fl is not None and not np.all((fl == 0) | (fl == 1)):
        bad = fl[(fl != 0) & (fl != 1)][0]
        raise _fail(path, f"the {what} flag must be 0 or 1, found {bad:g}")
    return fl


def read_particles(path, domain: Domain | None = None, comm: Any = None,
                   spacing: float | None = None):
    """Particles from a file.

    Parameters
    ----------
    path : str or os.PathLike
        ``.npy`` or ``.csv``/``.txt``: without a header, columns x, y[, boundary]; with a
        header line (or a structured ``.npy``), the columns it names, any of
        :data:`COLUMNS` (x, y, z, boundary, dirichlet, value; x and y needed; z only
        with a 3D domain). Or any mesh meshio reads: points, and optional ``boundary``,
        ``dirichlet`` and ``value`` point fields.
    domain : Domain, optional
        The domain the particles fill. Default: a mesh file's own boundary
        (:func:`read_mesh_geometry`); a table needs it.
    comm : mpi4py communicator, optional
        Every rank reads the file and keeps only rows [r·n/p, (r+1)·n/p) (a ``.npy`` is
        memory-mapped, so only that share is loaded); ids and totals are agreed with
        :func:`~sphpetsc.particles.core.from_arrays`. Collective.
    spacing : float, optional
        The mean spacing dx (h = κ·dx); default sqrt(|D| / N).

    Returns
    -------
    Particles

    Notes
    -----
    A ``dirichlet`` column (0/1) flags particles whose value is given whatever the boundary
    conditions say (a free surface), the ``value`` column their values (NaN or no column:
    the problem's g); see :func:`~sphpetsc.particles.core.from_arrays`.
    With a ``boundary`` column or field (0 = interior, nonzero = boundary), the file says
    which particles are boundary particles. Without one, points that lie on ∂D (within
    1e-9·dx) are the boundary particles; if no point lies on ∂D, boundary particles are
    placed along ∂D at about the spacing.

    Raises
    ------
    ValueError
        ``FILE: why``, e.g. ``FILE: 1,203 particles lie outside the domain (first: (1.2,
        0.4))``; with ``comm`` on every rank.
    """
    from sphpetsc.parallel.collective import collective_errors
    from sphpetsc.particles.core import _split, from_arrays

    rank, size = (0, 1) if comm is None else (comm.Get_rank(), comm.Get_size())
    with collective_errors(comm, "read_particles"):
        p = Path(path)
        if not p.is_file():
            raise _fail(path, "no such file")
        if p.suffix.lower() in (".npy", ".csv", ".txt", ".dat", ".xy"):
            table, columns = _read_table(path)
            dim = int(getattr(domain, "dim", 2))
            if "z" in columns and dim != 3:
                raise _fail(path, "has a z column: 3D particle files need a 3D domain")
            if domain is None:
                raise _fail(path, "a table of points needs a domain (pass domain=, or "
                                  "--domain on the command line)")
            col = {name: table[:, i] for i, name in enumerate(columns)}
            pts_all = np.column_stack([col[c] for c in ("x", "y", "z")[:dim]])
            flag, dflag, dval = col.get("boundary"), col.get("dirichlet"), col.get("value")
        else:
            mesh = _read_mesh(path)
            pts_all = _planar(path, mesh.points)

            def field(name):
                v = mesh.point_data.get(name)
                return (None if v is None else
                        np.asarray(v, dtype=float).reshape(len(pts_all), -1)[:, 0])

            flag, dflag, dval = field("boundary"), field("dirichlet"), field("value")
            if domain is None:
                domain = read_mesh_geometry(path)
        if dval is not None and dflag is None:
            raise _fail(path, "has values but no dirichlet flags; the value column gives "
                              "the values of the particles flagged dirichlet")
        n = len(pts_all)
        if n == 0:
            raise _fail(path, "contains no particles")
        a, b = _split(n, (rank, size))
        pts = np.array(pts_all[a:b], dtype=float)
        fl = None if flag is None else np.array(flag[a:b], dtype=float)
        dfl = None if dflag is None else np.array(dflag[a:b], dtype=float)
        dvl = None if dval is None else np.array(dval[a:b], dtype=float)
        if not np.all(np.isfinite(pts)):
            raise _fail(path, "particles contain NaN or infinite coordinates")
        _flag_column(path, fl, "boundary")
        _flag_column(path, dfl, "dirichlet")
        dx = spacing if spacing is not None else float(np.sqrt(domain.area / n))
        tol = 1e-9 * dx
        d = domain.distance(pts)
        out = d < -tol
        on = np.abs(d) <= tol
        first_out = tuple(pts[np.flatnonzero(out)[0]]) if out.any() else None
        if fl is not None:
            isb = fl != 0
            off = isb & ~on
            first_off = tuple(pts[np.flatnonzero(off)[0]]) if off.any() else None
            out &= ~isb
            n_off = int(off.sum())
        else:
            isb = on
            first_off, n_off = None, 0
    stats = [(int(out.sum()), first_out, n_off, first_off, int(isb.sum()))]
    if comm is not None:
        stats = comm.allgather(stats[0])
    n_out = sum(s[0] for s in stats)
    n_off = sum(s[2] for s in stats)
    n_bnd = sum(s[4] for s in stats)
    if n_out:
        f = next(s[1] for s in stats if s[1] is not None)
        raise _fail(path, f"{n_out:,} particles lie outside the domain (first: "
                          f"({f[0]:.6g}, {f[1]:.6g}))")
    if n_off:
        f = next(s[3] for s in stats if s[3] is not None)
        raise _fail(path, f"{n_off:,} particles flagged as boundary are not on ∂D (first: "
                          f"({f[0]:.6g}, {f[1]:.6g}))")
    boundary = pts[isb] if (fl is not None or n_bnd) else None
    flags = values = None
    if dfl is not None:
        # from_arrays takes the interior rows' flags, then the boundary rows' (if given)
        order = [~isb] + ([isb] if boundary is not None else [])
        flags = np.concatenate([dfl[m] for m in order]) != 0
        if dvl is not None:
            values = np.concatenate([dvl[m] for m in order])
            values = np.where(flags, values, np.nan)
    try:
        parts = from_arrays(domain, pts[~isb], boundary, spacing=spacing, comm=comm,
                            dirichlet=flags, values=values)
    except ValueError as exc:
        raise _fail(path, str(exc)) from None
    return parts
