"""Particles from files (:func:`read_particles`): ``.npy``, ``.csv``/``.txt`` tables (columns
x, y[, boundary], or those a header names: x, y, z, boundary, dirichlet, value) or any
meshio format (optional ``boundary``, ``dirichlet`` and ``value`` point fields).

Every problem with a file is one ``ValueError`` line that starts with the file name.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from sphpetsc.geometry.protocol import Domain
from sphpetsc.geometry.readers import file_error, planar_points, read_mesh, read_mesh_geometry
from sphpetsc.particles.arrays import from_arrays
from sphpetsc.particles.layouts import block_range
from sphpetsc.particles.validation import mean_spacing

__all__ = ["COLUMNS", "read_particles"]

#: Columns a particle table may name in its header (or a structured .npy in its fields).
COLUMNS = ("x", "y", "z", "boundary", "dirichlet", "value")


def _header_columns(path, names: list[str]) -> tuple[str, ...]:
    """The column names of a header (or structured array), checked."""
    names = [n.strip().lower() for n in names]
    bad = [n for n in names if n not in COLUMNS]
    if bad:
        raise file_error(path, f"unknown column {bad[0]!r} in the header; the columns are "
                          f"{', '.join(COLUMNS)} (x and y needed)")
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise file_error(path, f"the header names column {dup[0]!r} twice")
    if "x" not in names or "y" not in names:
        raise file_error(path, f"the header {', '.join(names)} lacks x or y; the columns are "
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
            raise file_error(path, f"cannot be read as a .npy array ({type(exc).__name__}: "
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
            raise file_error(path, f"is not a table of numbers x, y[, boundary] ({exc})") from None
    try:
        arr = np.asarray(arr, dtype=float)
    except (TypeError, ValueError):
        raise file_error(path, f"holds {arr.dtype} data; numbers x, y[, boundary] are needed"
                    ) from None
    if columns is None:
        if arr.ndim != 2 or arr.shape[1] not in (2, 3):
            raise file_error(path, f"holds an array of shape {arr.shape}; columns x, y[, boundary] "
                              "are needed (or a header naming the columns "
                              f"{', '.join(COLUMNS)})")
        columns = COLUMNS[:2] + (("boundary",) if arr.shape[1] == 3 else ())
    elif arr.ndim != 2 or arr.shape[1] != len(columns):
        raise file_error(path, f"holds an array of shape {arr.shape}; the header names "
                          f"{len(columns)} columns ({', '.join(columns)})")
    return arr, columns


def _flag_column(path, fl: np.ndarray | None, what: str) -> np.ndarray | None:
    """A 0/1 column (boundary or dirichlet), checked."""
    if fl is not None and not np.all((fl == 0) | (fl == 1)):
        bad = fl[(fl != 0) & (fl != 1)][0]
        raise file_error(path, f"the {what} flag must be 0 or 1, found {bad:g}")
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
        :func:`~sphpetsc.particles.arrays.from_arrays`. Collective.
    spacing : float, optional
        The mean spacing dx (h = κ·dx); default sqrt(|D| / N).

    Returns
    -------
    Particles

    Notes
    -----
    A ``dirichlet`` column (0/1) flags particles whose value is given whatever the boundary
    conditions say (a free surface), the ``value`` column their values (NaN or no column:
    the problem's g); see :func:`~sphpetsc.particles.arrays.from_arrays`.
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
    from sphpetsc.collective import collective_errors

    rank, size = (0, 1) if comm is None else (comm.Get_rank(), comm.Get_size())
    with collective_errors(comm, "read_particles"):
        p = Path(path)
        if not p.is_file():
            raise file_error(path, "no such file")
        if p.suffix.lower() in (".npy", ".csv", ".txt", ".dat", ".xy"):
            table, columns = _read_table(path)
            dim = int(getattr(domain, "dim", 2))
            if "z" in columns and dim != 3:
                raise file_error(path, "has a z column: 3D particle files need a 3D domain")
            if domain is None:
                raise file_error(path, "a table of points needs a domain (pass domain=, or "
                                  "--domain on the command line)")
            col = {name: table[:, i] for i, name in enumerate(columns)}
            pts_all = np.column_stack([col[c] for c in ("x", "y", "z")[:dim]])
            flag, dflag, dval = col.get("boundary"), col.get("dirichlet"), col.get("value")
        else:
            mesh = read_mesh(path)
            pts_all = planar_points(path, mesh.points)

            def field(name):
                v = mesh.point_data.get(name)
                return (None if v is None else
                        np.asarray(v, dtype=float).reshape(len(pts_all), -1)[:, 0])

            flag, dflag, dval = field("boundary"), field("dirichlet"), field("value")
            if domain is None:
                domain = read_mesh_geometry(path)
        if dval is not None and dflag is None:
            raise file_error(path, "has values but no dirichlet flags; the value column gives "
                              "the values of the particles flagged dirichlet")
        n = len(pts_all)
        if n == 0:
            raise file_error(path, "contains no particles")
        a, b = block_range(n, (rank, size))
        pts = np.array(pts_all[a:b], dtype=float)
        fl = None if flag is None else np.array(flag[a:b], dtype=float)
        dfl = None if dflag is None else np.array(dflag[a:b], dtype=float)
        dvl = None if dval is None else np.array(dval[a:b], dtype=float)
        if not np.all(np.isfinite(pts)):
            raise file_error(path, "particles contain NaN or infinite coordinates")
        _flag_column(path, fl, "boundary")
        _flag_column(path, dfl, "dirichlet")
        dx = spacing if spacing is not None else mean_spacing(domain, n)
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
        raise file_error(path, f"{n_out:,} particles lie outside the domain (first: "
                          f"({', '.join(f'{v:.6g}' for v in f)}))")
    if n_off:
        f = next(s[3] for s in stats if s[3] is not None)
        raise file_error(path, f"{n_off:,} particles flagged as boundary are not on ∂D (first: "
                          f"({', '.join(f'{v:.6g}' for v in f)}))")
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
        raise file_error(path, str(exc)) from None
    return parts
