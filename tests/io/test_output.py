"""ParaView output (sphpetsc.io.output): VTU/PVTU round trips, names, atomicity, MPI pieces."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from pathlib import Path

import meshio
import numpy as np
import pytest
import vtk
from conftest import run_mpi_json
from vtk.util.numpy_support import vtk_to_numpy

from sphpetsc.io import output, vtu
from sphpetsc.io.output import (
    atomic_write,
    read_solution,
    resolve_output,
    write_json,
    write_solution,
)

VTK_VERTEX = 1


def sample(n: int, dim: int = 2, seed: int = 0):
    """n points in 2-D or 3-D and fields of every kind of dtype we support."""
    rng = np.random.default_rng(seed)
    pts = rng.random((n, dim))
    data = {
        "u": np.sin(3 * pts[:, 0]) + pts[:, 1] ** 2,
        "id": np.arange(n, dtype=np.int64) * 3 + 1,
        "rank": np.full(n, 2, dtype=np.int32),
        "f32": pts[:, 1].astype(np.float32),
        "boundary": pts[:, 0] > 0.5,
    }
    return pts, data


EXPECTED_TYPES = {"u": np.float64, "id": np.int64, "rank": np.int32, "f32": np.float32,
                  "boundary": np.uint8}


def files_in(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


def vtk_read(path: Path, parallel: bool = False):
    """Read with VTK's own XML reader; fail on any VTK error message."""
    reader = vtk.vtkXMLPUnstructuredGridReader() if parallel else vtk.vtkXMLUnstructuredGridReader()
    errors: list[str] = []
    reader.AddObserver("ErrorEvent", lambda obj, ev: errors.append(ev))
    reader.SetFileName(str(path))
    reader.Update()
    grid = reader.GetOutput()
    assert not errors, f"VTK reported errors reading {path}"
    pts = grid.GetPoints()
    points = np.zeros((0, 3)) if pts is None else vtk_to_numpy(pts.GetData())
    pd = grid.GetPointData()
    data = {pd.GetArrayName(i): vtk_to_numpy(pd.GetArray(i)) for i in range(pd.GetNumberOfArrays())}
    types = ([grid.GetCellType(i) for i in range(grid.GetNumberOfCells())]
             if grid.GetNumberOfCells() else [])
    return grid, points, data, types


def xml_types(path: Path, tag: str) -> dict[str, str]:
    """Name → type attribute of the data arrays named ``tag`` anywhere in an XML file."""
    return {e.get("Name"): e.get("type") for e in ET.parse(path).getroot().iter(tag)
            if e.get("Name") is not None}


def piece_point_data_types(path: Path) -> dict[str, str]:
    """Name → type of the point data arrays as meshio wrote them into a piece."""
    pd = ET.parse(path).getroot().find("UnstructuredGrid/Piece/PointData")
    return {e.get("Name"): e.get("type") for e in pd.iter("DataArray")}


# --------------------------------------------------------------------------------------------
# serial round trips


def test_serial_round_trip_meshio(tmp_path):
    pts, data = sample(50)
    out = write_solution(tmp_path / "u.vtu", pts, data)
    assert out == tmp_path / "u.vtu"
    assert files_in(tmp_path) == ["u.vtu"]

    mesh = meshio.read(out)
    for points, back in (read_solution(out), (mesh.points, mesh.point_data)):
        assert points.shape == (50, 3)
        np.testing.assert_array_equal(points[:, :2], pts)
        np.testing.assert_array_equal(points[:, 2], 0.0)
        assert sorted(back) == sorted(data)
        for name, values in data.items():
            assert back[name].dtype == EXPECTED_TYPES[name], name
            np.testing.assert_array_equal(back[name], values.astype(EXPECTED_TYPES[name]))
    # one vertex cell per point, and the VTK types in the file are the exact ones
    cells = meshio.read(out).cells
    assert [c.type for c in cells] == ["vertex"]
    np.testing.assert_array_equal(cells[0].data[:, 0], np.arange(50))
    assert xml_types(out, "DataArray")["rank"] == "Int32"
    assert xml_types(out, "DataArray")["boundary"] == "UInt8"


def test_serial_round_trip_vtk_reader(tmp_path):
    pts, data = sample(40, dim=3, seed=1)
    out = write_solution(tmp_path / "v.vtu", pts, data)
    grid, points, back, types = vtk_read(out)
    assert grid.GetNumberOfPoints() == 40
    assert types == [VTK_VERTEX] * 40
    np.testing.assert_array_equal(points, pts)
    assert sorted(back) == sorted(data)
    for name, values in data.items():
        assert back[name].dtype == EXPECTED_TYPES[name], name
        np.testing.assert_array_equal(back[name], values.astype(EXPECTED_TYPES[name]))


def test_serial_empty_and_single_piece_pvtu(tmp_path):
    # 0 points: VTK reads it, and so does read_solution (meshio itself cannot)
    out = write_solution(tmp_path / "e.vtu", np.zeros((0, 2)), {"u": np.zeros(0)})
    grid, points, back, _ = vtk_read(out)
    assert grid.GetNumberOfPoints() == 0 and list(back) == ["u"]
    points, back = read_solution(out)
    assert points.shape == (0, 3) and back["u"].dtype == np.float64 and back["u"].size == 0

    # serial with a .pvtu name: an index with one piece, readable by VTK
    pts, data = sample(30, seed=2)
    out = write_solution(tmp_path / "one.pvtu", pts, data)
    assert out == tmp_path / "one.pvtu"
    assert files_in(tmp_path) == ["e.vtu", "one.pvtu", "one_0000.vtu"]
    grid, points, back, _ = vtk_read(out, parallel=True)
    np.testing.assert_array_equal(points[:, :2], pts)
    np.testing.assert_array_equal(back["id"], data["id"])
    points2, back2 = read_solution(out)
    np.testing.assert_array_equal(points2, points)
    np.testing.assert_array_equal(back2["u"], data["u"])
    # the index declares the types the piece really has
    assert xml_types(out, "PDataArray") == piece_point_data_types(tmp_path / "one_0000.vtu")


def test_bad_point_data_rejected(tmp_path):
    pts, _ = sample(5)
    with pytest.raises(ValueError, match="points must have shape"):
        write_solution(tmp_path / "a.vtu", np.zeros((5, 4)), {})
    with pytest.raises(ValueError, match=r"point_data\['u'\] must be 1-D of length 5"):
        write_solution(tmp_path / "a.vtu", pts, {"u": np.zeros(4)})
    with pytest.raises(ValueError, match="1-D"):
        write_solution(tmp_path / "a.vtu", pts, {"u": np.zeros((5, 2))})
    with pytest.raises(TypeError, match="dtype complex128"):
        write_solution(tmp_path / "a.vtu", pts, {"u": np.zeros(5, dtype=complex)})
    assert files_in(tmp_path) == []


# --------------------------------------------------------------------------------------------
# output names


@pytest.mark.parametrize(("name", "nranks", "expected"), [
    ("a.vtu", 1, "a.vtu"),
    ("a.vtu", 2, "a.pvtu"),
    ("a.pvtu", 1, "a.pvtu"),
    ("a.pvtu", 3, "a.pvtu"),
    ("run.1.vtu", 4, "run.1.pvtu"),
    ("new/", 1, "new/solution.vtu"),
    ("new/", 2, "new/solution.pvtu"),
    ("deep/er/b.vtu", 1, "deep/er/b.vtu"),
])
def test_resolve_output(tmp_path, name, nranks, expected):
    got = resolve_output(str(tmp_path) + "/" + name, nranks)
    assert got == tmp_path / expected
    assert list(tmp_path.iterdir()) == []  # checking a name creates nothing
    got = resolve_output(str(tmp_path) + "/" + name, nranks, create=True)
    assert got.parent.is_dir()  # the writer's call creates missing folders
    assert not got.exists()


def test_resolve_output_existing_folder(tmp_path):
    (tmp_path / "res").mkdir()
    # an existing folder counts even without the trailing slash, also as a Path
    assert resolve_output(tmp_path / "res", 1) == tmp_path / "res" / "solution.vtu"
    assert resolve_output(str(tmp_path / "res"), 2) == tmp_path / "res" / "solution.pvtu"


@pytest.mark.parametrize("name", ["a.vtk", "a.txt", "a.xdmf", "noext"])
def test_resolve_output_bad_extension(tmp_path, name):
    path = tmp_path / name
    with pytest.raises(ValueError, match=r"use a \.vtu or \.pvtu file name, or a folder") as exc:
        resolve_output(path, 1)
    assert str(path) in str(exc.value)
    with pytest.raises(ValueError, match=r"use a \.vtu or \.pvtu"):
        write_solution(path, *sample(3))
    assert files_in(tmp_path) == []


# --------------------------------------------------------------------------------------------
# atomicity


def test_atomic_write_success_and_temp_name(tmp_path):
    target = tmp_path / "u.vtu"
    target.write_text("old")
    with atomic_write(target) as tmp:
        assert tmp.parent == tmp_path
        assert tmp.name.startswith(".u.tmp") and tmp.suffix == ".vtu"
        tmp.write_text("new")
        assert target.read_text() == "old"  # not touched until the block ends
    assert target.read_text() == "new"
    assert files_in(tmp_path) == ["u.vtu"]


def test_atomic_write_exception_leaves_nothing(tmp_path):
    target = tmp_path / "u.vtu"
    with pytest.raises(KeyError), atomic_write(target) as tmp:
        tmp.write_text("half")
        raise KeyError("boom")
    assert files_in(tmp_path) == []

    target.write_text("good")
    with pytest.raises(RuntimeError, match="boom"), atomic_write(target) as tmp:
        tmp.write_text("half")
        raise RuntimeError("boom")
    assert files_in(tmp_path) == ["u.vtu"]
    assert target.read_text() == "good"


def test_atomic_write_nothing_written(tmp_path):
    with pytest.raises(FileNotFoundError, match="nothing was written"), \
            atomic_write(tmp_path / "x.json"):
        pass
    assert files_in(tmp_path) == []


def test_write_solution_failure_keeps_good_file(tmp_path, monkeypatch):
    pts, data = sample(20)
    out = write_solution(tmp_path / "u.vtu", pts, data)
    good = out.read_bytes()

    # bad input: rejected before anything is written
    with pytest.raises(ValueError, match="length 20"):
        write_solution(out, pts, {**data, "u": np.zeros(19)})
    assert out.read_bytes() == good
    assert files_in(tmp_path) == ["u.vtu"]

    # a failure while writing (disk full after half the file): old file intact, no temp left
    def half_write(path, mesh, **kwargs):
        Path(path).write_text("<?xml version=")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(vtu.meshio, "write", half_write)
    with pytest.raises(OSError, match="No space left"):
        write_solution(out, pts * 2, data)
    with pytest.raises(OSError, match="No space left"):
        write_solution(tmp_path / "p.pvtu", pts * 2, data)
    assert out.read_bytes() == good
    assert files_in(tmp_path) == ["u.vtu"]
    np.testing.assert_array_equal(read_solution(out)[1]["u"], data["u"])


def test_write_json(tmp_path):
    obj = {"n": np.int64(7), "x": np.float32(0.5), "ok": np.bool_(True),
           "a": np.arange(3), "m": np.eye(2), "nested": [{"y": np.float64(1.25)}, (1, 2)],
           np.int32(4): "key", "path": tmp_path}
    path = write_json(tmp_path / "sub" / "s.json", obj)
    text = path.read_text()
    assert text.endswith("}\n")
    assert '\n  "n": 7,' in text  # indent 2
    assert json.loads(text) == {"n": 7, "x": 0.5, "ok": True, "a": [0, 1, 2],
                                "m": [[1.0, 0.0], [0.0, 1.0]], "nested": [{"y": 1.25}, [1, 2]],
                                "4": "key", "path": str(tmp_path)}
    assert files_in(tmp_path / "sub") == ["s.json"]


def test_read_solution_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="no such solution file"):
        read_solution(tmp_path / "missing.vtu")
    with pytest.raises(ValueError, match=r"expected a \.vtu or \.pvtu"):
        read_solution(tmp_path / "x.csv")
    pts, data = sample(10)
    out = write_solution(tmp_path / "p.pvtu", pts, data)
    (tmp_path / "p_0000.vtu").unlink()
    missing = r"piece .*p_0000\.vtu listed in .*p\.pvtu is missing"
    with pytest.raises(FileNotFoundError, match=missing):
        read_solution(out)
    (tmp_path / "bad.vtu").write_text("not xml")
    with pytest.raises(ValueError, match="not a valid VTU"):
        read_solution(tmp_path / "bad.vtu")


# --------------------------------------------------------------------------------------------
# MPI: 2 and 3 ranks

def expected_global(counts):
    total = sum(counts)
    ids = np.arange(total)
    x = ids / total
    y = (ids * 7 % total) / total
    rank = np.repeat(np.arange(len(counts)), counts).astype(np.int32)
    return ids, np.column_stack([x, y, np.zeros(total)]), {
        "id": ids, "u": np.sin(3 * x) + y, "rank": rank, "flag": (x > 0.5).astype(np.uint8)}


def check_parallel_result(main: Path, counts):
    ids, pts, data = expected_global(counts)
    nranks = len(counts)
    pieces = [f"{main.stem}_{r:04d}.vtu" for r in range(nranks)]
    assert files_in(main.parent) == sorted([main.name, *pieces])  # no temp files
    # the index: one Piece per rank, types equal to those in the pieces
    root = ET.parse(main).getroot()
    assert root.get("type") == "PUnstructuredGrid" and root.get("header_type") == "UInt64"
    assert [p.get("Source") for p in root.iter("Piece")] == pieces
    declared = xml_types(main, "PDataArray")
    assert declared == {"id": "Int64", "u": "Float64", "rank": "Int32", "flag": "UInt8"}
    for piece, piece_n in zip(pieces, counts):
        assert piece_point_data_types(main.parent / piece) == declared
        assert vtk_read(main.parent / piece)[0].GetNumberOfPoints() == piece_n

    grid, vpts, vdata, types = vtk_read(main, parallel=True)
    assert grid.GetNumberOfPoints() == sum(counts)
    assert types == [VTK_VERTEX] * sum(counts)
    rpts, rdata = read_solution(main)
    for points, back in ((vpts, vdata), (rpts, rdata)):
        assert sorted(back) == sorted(data)
        order = np.argsort(back["id"])
        np.testing.assert_array_equal(back["id"][order], ids)
        np.testing.assert_allclose(points[order], pts, rtol=0, atol=0)
        for name, values in data.items():
            assert back[name].dtype == values.dtype, name
            np.testing.assert_array_equal(back[name][order], values, err_msg=name)
    # read_solution keeps rank order: the rank field is sorted
    np.testing.assert_array_equal(rdata["rank"], data["rank"])


@pytest.mark.mpi
@pytest.mark.parametrize("counts", [[7, 5], [6, 0, 5]], ids=["2ranks", "3ranks-empty"])
def test_mpi_pvtu(tmp_path, counts):
    target = tmp_path / "res" / "u.vtu"  # a .vtu name on several ranks → u.pvtu
    wrote = run_mpi_json(len(counts), "write_solution_ranks", target, *counts, timeout=60)
    main = tmp_path / "res" / "u.pvtu"
    assert wrote == [str(main)] * len(counts)
    check_parallel_result(main, counts)


@pytest.mark.mpi
@pytest.mark.parametrize(("mode", "nranks", "rank0_error"), [
    ("bad_length", 2, "RankError: output failed on rank 1: ValueError: point_data['u']"),
    ("write_error", 3, "RankError: output failed on rank 1: OSError: [Errno 28]"),
    ("names_differ", 2, "ValueError: write_solution: rank 1 gave point_data"),
], ids=["bad_length-2ranks", "write_error-3ranks", "names_differ-2ranks"])
def test_mpi_failure_on_one_rank(tmp_path, mode, nranks, rank0_error):
    counts = [5] * nranks
    folder = tmp_path / "out"
    target = folder / "u.pvtu"
    run_mpi_json(nranks, "write_solution_ranks", target, *counts, timeout=60)
    before = {name: (folder / name).read_bytes() for name in files_in(folder)}
    assert len(before) == nranks + 1

    got = run_mpi_json(nranks, "write_solution_fails", mode, target, timeout=60)
    assert all(r["failed"] for r in got), got  # every rank raised, none hung
    reports = [r["status"] for r in got]
    assert reports[0].startswith(rank0_error), reports
    if mode == "names_differ":  # detected collectively: the same error everywhere
        assert reports[1].startswith("ValueError: write_solution: rank 1"), reports
    else:  # rank 1 raises its own error
        assert reports[1].startswith(rank0_error.split(": ", 2)[2]), reports
    for report in reports[2:]:
        assert report.startswith(rank0_error), reports
    # nothing new on disk, no temp files, the previous result intact and readable
    assert {name: (folder / name).read_bytes() for name in files_in(folder)} == before
    check_parallel_result(target, counts)


# --------------------------------------------------------------------------------------------
# the up-front check that the output folder takes files


def _read_only_bind(folder: Path) -> bool:
    """Remount ``folder`` onto itself read-only; False where mounts are not allowed."""
    import subprocess

    def mount(*args: str) -> bool:
        try:
            return subprocess.run(["mount", *args], capture_output=True,
                                  timeout=20).returncode == 0
        except (OSError, subprocess.TimeoutExpired):
            return False

    if not mount("--bind", str(folder), str(folder)):
        return False
    if not mount("-o", "remount,bind,ro", str(folder)):
        subprocess.run(["umount", "-l", str(folder)], capture_output=True, timeout=20)
        return False
    return True


def _umount(folder: Path) -> None:
    import subprocess

    subprocess.run(["umount", "-l", str(folder)], capture_output=True, timeout=20)


def test_check_writable_accepts_a_new_folder_without_creating_it(tmp_path):
    main = output.check_writable(tmp_path / "a" / "b" / "run.vtu")
    assert main == tmp_path / "a" / "b" / "run.vtu"
    assert list(tmp_path.iterdir()) == []  # no probe file and no folder left behind
    assert output.check_writable(tmp_path) == tmp_path / "solution.vtu"
    assert list(tmp_path.iterdir()) == []


def test_check_writable_names_a_file_in_the_way(tmp_path):
    (tmp_path / "f").write_text("x")
    with pytest.raises(output.OutputNotWritableError, match=r"'.*/f' is not a folder") as exc:
        output.check_writable(tmp_path / "f" / "run.vtu")
    assert isinstance(exc.value, ValueError) and isinstance(exc.value, OSError)
    with pytest.raises(ValueError, match=r"use a \.vtu or \.pvtu file name"):
        output.check_writable(tmp_path / "run.txt")


def test_read_only_folder_fails_up_front_and_in_write_solution(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    pts, data = sample(10)
    write_solution(ro / "old.vtu", pts, data)
    before = (ro / "old.vtu").read_bytes()
    if not _read_only_bind(ro):
        pytest.skip("NOT TESTED here: a read-only output folder (read-only bind mounts are "
                    "not allowed on this machine)")
    try:
        want = (rf"^cannot write output '{ro}/(new/)?run.vtu': folder '{ro}' is not writable "
                r"\(read-only file system\); choose another output folder or make this one "
                r"writable$")
        for name in ("run.vtu", "new/run.vtu"):
            with pytest.raises(output.OutputNotWritableError, match=want):
                output.check_writable(ro / name)
        with pytest.raises(output.OutputNotWritableError, match=want):
            write_solution(ro / "run.vtu", pts, data)
        assert sorted(p.name for p in ro.iterdir()) == ["old.vtu"]
        assert (ro / "old.vtu").read_bytes() == before
    finally:
        _umount(ro)


@pytest.mark.mpi
def test_check_writable_is_collective(tmp_path):
    """Rank 1's folder is read-only: both ranks raise (rank 0 names rank 1), none waits."""
    ro = tmp_path / "ro"
    ro.mkdir()
    if not _read_only_bind(ro):
        pytest.skip("NOT TESTED here: a read-only output folder (read-only bind mounts are "
                    "not allowed on this machine)")
    try:
        errors = run_mpi_json(2, "check_writable_ranks", ro, tmp_path / "ok")
    finally:
        _umount(ro)
    assert None not in errors, errors  # both ranks raised
    lines = [f"rank {r}: {e}" for r, e in enumerate(errors)]
    assert lines[0].startswith("rank 0: RankError: output failed on rank 1: "
                               "OutputNotWritableError: cannot write output"), lines
    assert "(read-only file system)" in lines[0]
    assert lines[1].startswith(f"rank 1: OutputNotWritableError: cannot write output "
                               f"'{ro}/solution.pvtu'"), lines
    assert not (tmp_path / "ok").exists()
