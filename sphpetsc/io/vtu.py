"""ParaView output: VTU / PVTU files of scattered points, written atomically (also under MPI).

A solution is a cloud of points with 1-D point fields (``u``, ``id``, ``rank``, ...). It is
written as an unstructured grid with one VTK vertex cell per point, so that ParaView shows the
points directly (Points representation) and filters such as *Delaunay 2D* apply.

* Serial: one ``.vtu`` file (or, if asked for, a ``.pvtu`` index with a single piece).
* Several MPI ranks: every rank writes its own piece ``<stem>_<rank:04d>.vtu`` next to the
  ``<stem>.pvtu`` index that rank 0 writes.

Files never appear half-written: everything goes to hidden temporary files first and is
renamed into place (:func:`os.replace`, atomic on POSIX) only once every rank has succeeded.
No module-level import of mpi4py: the communicator is always passed in (``None`` = serial).
"""

from __future__ import annotations

import os
import sys
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import meshio
import numpy as np

from sphpetsc.collective import SELF, agree, collective_errors
from sphpetsc.io.files import (
    PathLike,
    atomic_write,
    fsync_dir,
    fsync_file,
    remove_quietly,
    temp_path,
)
from sphpetsc.io.paths import check_writable, piece_name, resolve_output

if TYPE_CHECKING:  # pragma: no cover
    from mpi4py import MPI

__all__ = ["particle_point_data", "read_solution", "write_solution"]

#: numpy dtype → VTK XML ``type`` attribute; the same table meshio uses when it writes.
_VTK_TYPES: dict[np.dtype, str] = {
    np.dtype(np.int8): "Int8",
    np.dtype(np.uint8): "UInt8",
    np.dtype(np.int16): "Int16",
    np.dtype(np.uint16): "UInt16",
    np.dtype(np.int32): "Int32",
    np.dtype(np.uint32): "UInt32",
    np.dtype(np.int64): "Int64",
    np.dtype(np.uint64): "UInt64",
    np.dtype(np.float32): "Float32",
    np.dtype(np.float64): "Float64",
}
_NUMPY_TYPES: dict[str, np.dtype] = {v: k for k, v in _VTK_TYPES.items()}

_BYTE_ORDER = "LittleEndian" if sys.byteorder == "little" else "BigEndian"


def particle_point_data(particles: Any) -> dict[str, np.ndarray]:
    """The boundary description of particles as VTU point fields.

    ``tag`` (Int16): the boundary tag id of each boundary particle (an index into
    ``particles.tag_names``), −1 at interior particles; ``corner_tag`` likewise (−1 away
    from corners between two tags); ``normal``: the outward unit normal as a 3-component
    vector (zero at interior particles), for ParaView's glyphs; ``dirichlet`` (UInt8), if
    the user flagged particles Dirichlet. Nothing for particles without tags.
    """
    data: dict[str, np.ndarray] = {}
    if getattr(particles, "tags", None) is not None:
        data["tag"] = np.asarray(particles.tags, dtype=np.int16)
        data["corner_tag"] = np.asarray(particles.corner_tags, dtype=np.int16)
        nrm = np.asarray(particles.normals, dtype=np.float64)
        out = np.zeros((len(nrm), 3))
        out[:, :nrm.shape[1]] = nrm
        data["normal"] = out
    if getattr(particles, "dirichlet", None) is not None:
        data["dirichlet"] = np.asarray(particles.dirichlet, dtype=np.uint8)
    return data


def _prepare(points: Any, point_data: Mapping[str, Any]
             ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Check and convert one rank's data: points → (n, 3) float64, fields → VTK types,
    1-D or 3-component vectors (n, 3) (what ParaView's glyphs need)."""
    pts = np.asarray(points, dtype=np.float64)
    if pts.size == 0:
        pts = np.zeros((0, 3))
    if pts.ndim != 2 or pts.shape[1] not in (2, 3):
        raise ValueError(f"points must have shape (n, 2) or (n, 3), got {pts.shape}")
    n = pts.shape[0]
    if pts.shape[1] == 2:
        pts3 = np.zeros((n, 3))
        pts3[:, :2] = pts
        pts = pts3
    pts = np.ascontiguousarray(pts)
    if not isinstance(point_data, Mapping):
        raise TypeError(f"point_data must be a dict name -> array, got {type(point_data)}")
    data: dict[str, np.ndarray] = {}
    for name, values in point_data.items():
        if not isinstance(name, str) or not name:
            raise TypeError(f"point_data names must be non-empty strings, got {name!r}")
        arr = np.asarray(values)
        if not (arr.ndim == 1 or (arr.ndim == 2 and arr.shape[1] == 3)) or arr.shape[0] != n:
            raise ValueError(
                f"point_data[{name!r}] must be 1-D of length {n} (the number of points), "
                f"or a vector field of shape ({n}, 3), got shape {arr.shape}"
            )
        if arr.dtype == np.bool_:
            arr = arr.astype(np.uint8)
        elif arr.dtype.kind == "f" and arr.dtype.newbyteorder("=") not in _VTK_TYPES:
            arr = arr.astype(np.float64)  # float16, longdouble
        dtype = arr.dtype.newbyteorder("=")
        if dtype not in _VTK_TYPES:
            raise TypeError(
                f"point_data[{name!r}] has dtype {arr.dtype}; use a float, integer or bool array"
            )
        data[name] = np.ascontiguousarray(arr, dtype=dtype)
    return pts, data


def _signature(data: Mapping[str, np.ndarray]) -> list[tuple[str, str, int]]:
    """(name, VTK type, number of components) of each field."""
    return [(name, _VTK_TYPES[arr.dtype], 1 if arr.ndim == 1 else int(arr.shape[1]))
            for name, arr in data.items()]


def _write_vtu(path: Path, points: np.ndarray, data: Mapping[str, np.ndarray]) -> None:
    """Write one VTU (points (n, 3), one vertex cell per point) with meshio, then fsync it."""
    n = points.shape[0]
    cells = [meshio.CellBlock("vertex", np.arange(n, dtype=np.int64).reshape(-1, 1))]
    mesh = meshio.Mesh(points, cells, point_data=dict(data))
    # Uncompressed base64: meshio compresses in pure Python block by block, which makes a
    # zlib write ~14x slower (1e6 points: 3.5 s instead of 0.25 s) for a file only ~45 %
    # smaller; solver output in floating point hardly compresses anyway. UInt64 headers
    # allow arrays > 4 GiB.
    meshio.write(path, mesh, file_format="vtu", binary=True, compression=None,
                 header_type="UInt64")
    fsync_file(path)


def _write_pvtu(path: Path, signature: list[tuple[str, str, int]], sources: list[str]
                ) -> None:
    """Write the PUnstructuredGrid XML index: field names/types and one Piece per rank."""
    root = ET.Element("VTKFile", type="PUnstructuredGrid", version="0.1",
                      byte_order=_BYTE_ORDER, header_type="UInt64")
    grid = ET.SubElement(root, "PUnstructuredGrid", GhostLevel="0")
    ppd = ET.SubElement(grid, "PPointData")
    for name, vtk_type, ncomp in signature:
        ET.SubElement(ppd, "PDataArray", type=vtk_type, Name=name,
                      NumberOfComponents=str(ncomp))
    ppts = ET.SubElement(grid, "PPoints")
    ET.SubElement(ppts, "PDataArray", type="Float64", NumberOfComponents="3")
    for source in sources:
        ET.SubElement(grid, "Piece", Source=source)
    ET.indent(root)
    text = '<?xml version="1.0"?>\n' + ET.tostring(root, encoding="unicode") + "\n"
    path.write_text(text, encoding="utf-8")
    fsync_file(path)


def write_solution(path: PathLike, points: Any, point_data: Mapping[str, Any],
                   comm: MPI.Comm | None = None) -> Path:
    """Write this rank's points and point fields for ParaView (collective over ``comm``).

    Parameters
    ----------
    path : str or os.PathLike
        A ``.vtu`` / ``.pvtu`` name or a folder; see :func:`resolve_output`. Must be the same
        on every rank.
    points : array_like, shape (n, 2) or (n, 3)
        This rank's points (``n`` may be 0 on some ranks). 2-D points get z = 0.
    point_data : dict of str to array_like
        Field name → 1-D array of length ``n``, or a vector field (n, 3) (3 components, so
        that ParaView's glyphs work; pad a 2-D vector with z = 0). Float32/64 and
        integer arrays keep their type (e.g. int32 stays Int32, int64 stays Int64); bool
        becomes uint8. Every rank must give the same names; a rank with 0 points adopts
        the types of the others.
    comm : mpi4py.MPI.Comm or None
        The communicator of the writing ranks; ``None`` for a serial write.

    Returns
    -------
    pathlib.Path
        The main file (``.vtu``, or the ``.pvtu`` index), the same on all ranks.

    Raises
    ------
    ValueError, TypeError
        Bad points or point_data (on the rank that gave them), or names/types that differ
        between ranks (on all ranks), or a bad output name.
    OSError
        The write failed on this rank.
    sphpetsc.collective.RankError
        ``"output failed on rank k: ..."`` on the ranks that did not fail themselves.

    Notes
    -----
    With several ranks (or a ``.pvtu`` name) rank ``r`` writes the piece
    ``<stem>_<r:04d>.vtu`` next to ``<stem>.pvtu``; the pieces are named per rank, and pieces
    of an earlier run with more ranks are not removed (the new ``.pvtu`` does not list them).

    The write is all-or-nothing across ranks: each rank writes its piece (and rank 0 the
    index) to hidden temporary files; only when every rank has succeeded are they renamed into
    place, pieces first, the index last. If any rank fails, all temporary files are removed
    and every rank raises, so a previous result at the same path stays intact and no rank
    hangs. (Only a failure of the final renames themselves, which cannot run out of space,
    could leave new pieces beside an old index; all ranks raise then too.)
    """
    comm_: Any = SELF if comm is None else comm
    rank, size = comm_.Get_rank(), comm_.Get_size()

    # 1. check the input and the output name on every rank, then compare across ranks
    # (an unwritable folder is one clear line, the same as the up-front check's)
    check_writable(path, comm_)
    with collective_errors(comm_, "output"):
        main = resolve_output(path, size, create=True)
        pts, data = _prepare(points, point_data)
    info = comm_.allgather((None, os.fspath(main), pts.shape[0], _signature(data)))
    if any(p != info[0][1] for _, p, _, _ in info):
        raise ValueError(f"write_solution: ranks gave different paths: {[i[1] for i in info]}")
    signature = _common_signature(info)
    if pts.shape[0] == 0:  # an empty rank takes the field types of the others
        data = {name: np.zeros((0, c) if c > 1 else 0, dtype=_NUMPY_TYPES[t])
                for name, t, c in signature}
    else:
        data = {name: data[name] for name, _, _ in signature}

    if main.suffix.lower() == ".vtu":  # one rank, plain VTU
        with atomic_write(main) as tmp:
            _write_vtu(tmp, pts, data)
        return main

    # 2. write the piece (and on rank 0 the index) to temporary files
    piece = main.with_name(piece_name(main, rank))
    tmp_piece: Path | None = temp_path(piece)
    tmp_index: Path | None = temp_path(main) if rank == 0 else None
    err = None
    try:
        _write_vtu(tmp_piece, pts, data)
        if tmp_index is not None:
            _write_pvtu(tmp_index, signature, [piece_name(main, r) for r in range(size)])
    except Exception as exc:
        err = exc
    try:
        agree(comm_, err, "output")
        # 3. everyone succeeded: pieces into place, then the index
        err = None
        try:
            os.replace(tmp_piece, piece)
            tmp_piece = None
        except Exception as exc:
            err = exc
        agree(comm_, err, "output")
        err = None
        if tmp_index is not None:
            try:
                os.replace(tmp_index, main)
                tmp_index = None
                fsync_dir(main.parent)
            except Exception as exc:
                err = exc
        agree(comm_, err, "output")
    finally:
        remove_quietly(tmp_piece)
        remove_quietly(tmp_index)
    return main


def _common_signature(info: list[tuple[Any, str, int, list[tuple[str, str, int]]]]
                      ) -> list[tuple[str, str, int]]:
    """The field names/types all ranks agree on (ranks with 0 points only need the names)."""
    ref_rank = next((r for r, i in enumerate(info) if i[2] > 0), 0)
    ref = info[ref_rank][3]
    ref_names = sorted(name for name, _, _ in ref)

    def types(sig):
        return {name: t if c == 1 else f"{t}×{c}" for name, t, c in sig}

    for r, (_, _, n, sig) in enumerate(info):
        if sorted(name for name, _, _ in sig) != ref_names:
            raise ValueError(
                f"write_solution: rank {r} gave point_data {sorted(types(sig))}, "
                f"rank {ref_rank} gave {ref_names}"
            )
        if n > 0 and types(sig) != types(ref):
            raise ValueError(
                f"write_solution: point_data types differ between ranks: rank {r} "
                f"{types(sig)}, rank {ref_rank} {types(ref)}"
            )
    return ref


def _vtu_number_of_points(path: Path) -> int:
    """NumberOfPoints of the (first) Piece, reading only the start of the file."""
    try:
        with open(path, "rb") as f:
            for _, elem in ET.iterparse(f, events=("start",)):
                if elem.tag == "Piece":
                    return int(elem.get("NumberOfPoints", "-1"))
    except ET.ParseError as exc:
        raise ValueError(f"{path} is not a valid VTU (XML) file: {exc}") from exc
    raise ValueError(f"{path} is not a VTU file: no <Piece> element")


def _read_empty_vtu(path: Path) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """A piece with 0 points (meshio cannot read those): typed empty arrays from the XML."""
    piece = ET.parse(path).getroot().find("UnstructuredGrid/Piece")
    data: dict[str, np.ndarray] = {}
    pd = piece.find("PointData") if piece is not None else None
    if pd is not None:
        for da in pd.findall("DataArray"):
            dtype = _NUMPY_TYPES.get(da.get("type", "Float64"), np.dtype(np.float64))
            ncomp = int(da.get("NumberOfComponents", "1"))
            data[da.get("Name", "")] = np.zeros((0, ncomp) if ncomp > 1 else 0, dtype=dtype)
    return np.zeros((0, 3)), data


def _read_vtu(path: Path) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    if not path.is_file():
        raise FileNotFoundError(f"no such VTU file: {path}")
    if _vtu_number_of_points(path) == 0:
        return _read_empty_vtu(path)
    mesh = meshio.read(path, file_format="vtu")
    pts = np.asarray(mesh.points, dtype=np.float64)
    if pts.shape[1] == 2:
        pts = np.column_stack([pts, np.zeros(len(pts))])
    data = {name: np.asarray(v) for name, v in mesh.point_data.items()}
    return pts, data


def read_solution(path: PathLike) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Read points and point fields back from a ``.vtu`` or ``.pvtu`` file.

    Parameters
    ----------
    path : str or os.PathLike
        A ``.vtu`` file (read with meshio) or a ``.pvtu`` index (its pieces are read with
        meshio and concatenated in the order listed, i.e. by rank).

    Returns
    -------
    points : numpy.ndarray, shape (n, 3)
        All points (float64).
    point_data : dict of str to numpy.ndarray
        Field name → array of length n (1-D, or (n, 3) for a vector field), with the type
        it was written with.

    Raises
    ------
    FileNotFoundError
        If the file, or a piece listed in the ``.pvtu``, does not exist.
    ValueError
        If the file is not a VTU/PVTU file, or a piece lacks a field of the index.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".vtu", ".pvtu"):
        raise ValueError(f"cannot read {str(path)!r}: expected a .vtu or .pvtu file")
    if not path.is_file():
        raise FileNotFoundError(f"no such solution file: {path}")
    if suffix == ".vtu":
        return _read_vtu(path)

    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise ValueError(f"{path} is not a valid PVTU (XML) file: {exc}") from exc
    grid = root.find("PUnstructuredGrid")
    if root.tag != "VTKFile" or root.get("type") != "PUnstructuredGrid" or grid is None:
        raise ValueError(f"{path} is not a PUnstructuredGrid (.pvtu) file")
    ppd = grid.find("PPointData")
    names = [] if ppd is None else [da.get("Name", "") for da in ppd.findall("PDataArray")]
    sources = [piece.get("Source") for piece in grid.findall("Piece")]
    if not sources or any(not s for s in sources):
        raise ValueError(f"{path} lists no pieces, or a <Piece> without Source")

    all_points: list[np.ndarray] = []
    all_data: dict[str, list[np.ndarray]] = {name: [] for name in names}
    for source in sources:
        piece = Path(source)
        if not piece.is_absolute():
            piece = path.parent / piece
        if not piece.is_file():
            raise FileNotFoundError(f"piece {piece} listed in {path} is missing")
        pts, data = _read_vtu(piece)
        missing = [name for name in names if name not in data]
        if missing:
            raise ValueError(f"piece {piece} of {path} lacks point data {missing}")
        all_points.append(pts)
        for name in names:
            all_data[name].append(data[name])
    return (np.concatenate(all_points),
            {name: np.concatenate(arrs) for name, arrs in all_data.items()})
