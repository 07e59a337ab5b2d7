"""Geometry and particles from files (issue 10). Every file is written by the test."""

from __future__ import annotations

import meshio
import numpy as np
import pytest
from conftest import run_mpi_json

import sphpetsc
from sphpetsc.geometry.meshes import write_plate_mesh
from sphpetsc.geometry.polygon import Polygon
from sphpetsc.geometry.readers import read_mesh_geometry, read_polygon_file
from sphpetsc.geometry.shapes import Disk, Rectangle
from sphpetsc.geometry.specs import domain_from_spec
from sphpetsc.particles.files import read_particles
from sphpetsc.particles.layouts import generate
from sphpetsc.problems.expressions import problem_from_strings
from sphpetsc.problems.problem import get_problem

HOLES = ((0.3, 0.35, 0.12), (0.68, 0.62, 0.15))


def _hole_area(n_seg: int, r: float) -> float:
    return 0.5 * n_seg * r * r * np.sin(2 * np.pi / n_seg)


# ---------------------------------------------------------------------------- mesh geometry


@pytest.mark.parametrize("ext", ["msh", "vtu", "vtk", "obj"])
def test_mesh_geometry_formats(tmp_path, ext):
    path = write_plate_mesh(tmp_path / f"plate.{'vtu' if ext == 'obj' else ext}", n=16,
                            holes=HOLES)
    if ext == "obj":  # meshio's .obj writer needs 3D points
        m = meshio.read(path)
        path = tmp_path / "plate.obj"
        meshio.write(path, meshio.Mesh(np.column_stack([m.points[:, :2], np.zeros(len(
            m.points))]), m.cells))
    dom = read_mesh_geometry(path)
    assert isinstance(dom, Polygon) and len(dom.holes) == 2
    assert dom.bounds == pytest.approx((0, 0, 1, 1))
    nseg = [len(h) for h in dom.holes]
    expect = 1 - sum(_hole_area(k, r) for k, (_, _, r) in zip(sorted(nseg), sorted(
        HOLES, key=lambda h: h[2])))
    assert dom.area == pytest.approx(expect, rel=1e-12)
    assert isinstance(domain_from_spec(f"mesh:{path}"), Polygon)


def test_mesh_line_cells_only(tmp_path):
    """A file with only the boundary's line cells (a square with a square hole)."""
    pts = np.array([[0, 0], [1, 0], [1, 1], [0, 1], [.4, .4], [.6, .4], [.6, .6], [.4, .6]],
                   dtype=float)
    lines = np.array([[0, 1], [1, 2], [2, 3], [3, 0], [4, 5], [5, 6], [6, 7], [7, 4]])
    path = tmp_path / "lines.vtu"
    meshio.write(path, meshio.Mesh(np.column_stack([pts, np.zeros(8)]), [("line", lines)]))
    dom = read_mesh_geometry(path)
    assert len(dom.holes) == 1 and dom.area == pytest.approx(0.96)


def _bad_mesh(tmp_path, kind):
    path = tmp_path / f"{kind}.vtu"
    if kind == "pinched":  # two triangles sharing one vertex: that vertex has 4 edges
        pts = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0]], dtype=float)
        meshio.write(path, meshio.Mesh(pts, [("triangle", np.array([[0, 1, 2], [0, 3, 4]]))]))
    elif kind == "nonplanar":
        pts = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 1.0]])
        meshio.write(path, meshio.Mesh(pts, [("triangle", np.array([[0, 1, 2]]))]))
    elif kind == "vertices":
        pts = np.column_stack([np.random.default_rng(0).random((5, 2)), np.zeros(5)])
        meshio.write(path, meshio.Mesh(pts, [("vertex", np.arange(5)[:, None])]))
    elif kind == "garbage":
        path = tmp_path / "garbage.vtu"
        path.write_text("this is not a mesh")
    return path


@pytest.mark.parametrize("kind,msg", [
    ("pinched", r"pinched\.vtu: its boundary is not a set of simple closed loops \(the point "
                r"\(0, 0\) has 4 boundary edges"),
    ("nonplanar", r"nonplanar\.vtu: is not planar \(z runs from 0 to 1\)"),
    ("vertices", r"vertices\.vtu: has no 2D cells and no line cells \(cell types: vertex\)"),
    ("garbage", r"garbage\.vtu: cannot be read as a mesh"),
])
def test_bad_mesh_files(tmp_path, kind, msg):
    path = _bad_mesh(tmp_path, kind)
    with pytest.raises(ValueError, match=msg) as exc:
        read_mesh_geometry(path)
    assert "\n" not in str(exc.value)


def test_missing_mesh_file(tmp_path):
    with pytest.raises(ValueError, match=r"none\.msh: no such file"):
        domain_from_spec(f"mesh:{tmp_path / 'none.msh'}")


# ---------------------------------------------------------------------------- polygon files


def test_polygon_file(tmp_path):
    path = tmp_path / "plate.txt"
    path.write_text("# a plate with a hole\n0.4 0.4\n0.6 0.4\n0.6 0.6\n0.4 0.6\n\n"
                    "0,0\n1,0\n1,1\n0,1\n")
    dom = read_polygon_file(path)  # the larger loop is the outer one, whatever the order
    assert dom.area == pytest.approx(0.96) and len(dom.holes) == 1
    assert isinstance(domain_from_spec(f"polygon:{path}"), Polygon)
    csv = tmp_path / "tri.csv"
    csv.write_text("x,y\n0,0\n1,0\n0,1\n")
    assert read_polygon_file(csv).area == pytest.approx(0.5)


@pytest.mark.parametrize("text,msg", [
    ("0 0\n1 0\n1 a\n", r"line 3: expected two numbers 'x y', got '1 a'"),
    ("0 0 0\n1 0\n1 1\n", r"line 1: expected two numbers"),
    ("# nothing\n", r"contains no vertices"),
    ("0 0\n1 1\n1 0\n0 1\n", r"polygon outer loop intersects itself"),
    ("0 0\n1 0\n1 1\n0 1\n\n2 2\n3 2\n3 3\n", r"polygon hole 0 lies outside the outer loop"),
    ("0 0\n1 0\n\n", r"has 2 distinct vertices"),
])
def test_bad_polygon_files(tmp_path, text, msg):
    path = tmp_path / "poly.txt"
    path.write_text(text)
    with pytest.raises(ValueError, match=msg) as exc:
        read_polygon_file(path)
    assert str(exc.value).startswith(str(path)) and "\n" not in str(exc.value)


# ---------------------------------------------------------------------------- particle files


def _flagged(parts):
    return np.column_stack([parts.points, parts.boundary.astype(float)])


@pytest.mark.parametrize("ext", ["npy", "csv", "vtu"])
def test_particle_files_round_trip(tmp_path, ext):
    dom = Disk(0, 0, 1)
    ref = generate(dom, 500, "halton", seed=3)
    tab = _flagged(ref)
    path = tmp_path / f"p.{ext}"
    if ext == "npy":
        np.save(path, tab)
    elif ext == "csv":
        np.savetxt(path, tab, delimiter=",", header="x,y,boundary", comments="")
    else:
        meshio.write(path, meshio.Mesh(np.column_stack([ref.points, np.zeros(len(ref))]),
                                       [("vertex", np.arange(len(ref))[:, None])],
                                       point_data={"boundary": tab[:, 2]}))
    p = read_particles(path, domain=dom)
    assert p.n_interior == 500 and p.n_boundary == ref.n_boundary
    assert np.array_equal(p.interior, ref.interior)
    assert np.array_equal(p.points[p.boundary], ref.points[ref.boundary])
    sol = sphpetsc.solve_serial(p, get_problem("u1"), sphpetsc.get_scheme("lsq"))
    assert sol.delta < 1e-10


def test_particles_without_flag_get_boundary(tmp_path):
    dom = Rectangle(0, 0, 1, 1)
    ref = generate(dom, 400, "halton", seed=1)
    path = tmp_path / "interior.npy"
    np.save(path, ref.interior)  # no boundary particles in the file: placed along ∂D
    p = read_particles(path, domain=dom)
    assert p.n_interior == 400 and p.n_boundary == len(dom.boundary_points(p.spacing))
    # a mesh's own nodes: those on ∂D become the boundary particles, the domain its boundary
    mesh = write_plate_mesh(tmp_path / "plate.vtu", n=16, holes=HOLES)
    q = read_particles(mesh)
    m = meshio.read(mesh)
    assert len(q) == len(m.points) and 0 < q.n_boundary < len(m.points)
    assert np.abs(q.domain.distance(q.points[q.boundary])).max() < 1e-12


@pytest.mark.parametrize("kind,msg", [
    ("outside", r"p\.npy: 2 particles lie outside the domain \(first: \(1\.5, 0\.5\)\)"),
    ("flag", r"p\.npy: the boundary flag must be 0 or 1, found 2"),
    ("offboundary", r"p\.npy: 1 particles flagged as boundary are not on ∂D \(first: "
                    r"\(0\.5, 0\.5\)\)"),
    ("shape", r"p\.npy: holds an array of shape \(3, 4\)"),
    ("nan", r"p\.npy: particles contain NaN"),
    ("empty", r"p\.npy: (contains no particles|holds an array of shape)"),
    ("duplicate", r"p\.npy: 1 pair\(s\) of duplicate particles"),
])
def test_bad_particle_files(tmp_path, kind, msg):
    path = tmp_path / "p.npy"
    good = np.array([[0.5, 0.5, 0], [0.2, 0.3, 0], [0.7, 0.1, 0]])
    arr = {"outside": np.vstack([good, [[1.5, 0.5, 0], [2, 2, 0]]]),
           "flag": np.vstack([good, [[0.1, 0.1, 2]]]),
           "offboundary": np.vstack([good[1:], [[0.5, 0.5, 1]]]),
           "shape": np.zeros((3, 4)),
           "nan": np.vstack([good, [[np.nan, 0.5, 0]]]),
           "empty": np.zeros((0, 3)),
           "duplicate": np.vstack([good, good[:1]])}[kind]
    np.save(path, arr)
    with pytest.raises(ValueError, match=msg) as exc:
        read_particles(path, domain=Rectangle())
    assert "\n" not in str(exc.value)


def test_particle_file_errors_other(tmp_path):
    with pytest.raises(ValueError, match=r"q\.npy: no such file"):
        read_particles(tmp_path / "q.npy", domain=Rectangle())
    path = tmp_path / "q.csv"
    np.savetxt(path, np.array([[0.5, 0.5]]))
    with pytest.raises(ValueError, match=r"q\.csv: a table of points needs a domain"):
        read_particles(path)
    path.write_text("x,y\n0.5,zz\n")
    with pytest.raises(ValueError, match=r"q\.csv: is not a table of numbers"):
        read_particles(path, domain=Rectangle())


@pytest.mark.mpi
def test_read_particles_shares_on_two_ranks(tmp_path):
    dom = Disk()
    ref = generate(dom, 400, "halton", seed=5)
    np.save(tmp_path / "p.npy", _flagged(ref))
    np.save(tmp_path / "bad.npy", np.vstack([_flagged(ref), [[3.0, 0.0, 0.0]]]))
    for r in run_mpi_json(2, "read_particles_shares", "p.npy", "bad.npy", timeout=120,
                          cwd=tmp_path):
        assert r["mine"] < r["total"], r  # each rank holds only its share
        assert r["ids_once"] and r["n_interior"] == 400, r
        assert r["error"] is not None, "no error"
        assert "1 particles lie outside the domain (first: (3, 0))" in r["error"], r["error"]


# ---------------------------------------------------------------------------- a solve


def test_order_on_msh_domain(tmp_path):
    """Order ≥ 1.8 (scheme lsq, Halton) on the domain of a gmsh file with two holes."""
    dom = read_mesh_geometry(write_plate_mesh(tmp_path / "plate.msh", n=24, holes=HOLES))
    prob = problem_from_strings(exact="cos(2*x)*exp(y) + x**2*y")
    counts = (2000, 5000, 12000)
    deltas = [sphpetsc.solve(generate(dom, n, "halton", seed=0), prob,
                             sphpetsc.get_scheme("lsq")).delta for n in counts]
    order = -2 * np.polyfit(np.log(counts), np.log(deltas), 1)[0]
    assert order >= 1.8, (order, deltas)
    exact = sphpetsc.solve_serial(generate(dom, 800, "halton"), get_problem("u1"),
                                  sphpetsc.get_scheme("lsq"))
    assert exact.delta < 1e-10


# ---------------------------------------------------------------------------- the picture


def test_plot_solution(tmp_path):
    from sphpetsc.io.plotting import masked_triangulation, plot_solution

    dom = read_mesh_geometry(write_plate_mesh(tmp_path / "plate.vtu", n=16, holes=HOLES))
    parts = generate(dom, 1500, "halton", seed=0)
    prob = problem_from_strings(exact="x*y + x")
    sol = sphpetsc.solve_serial(parts, prob, sphpetsc.get_scheme("lsq"))
    bnd = parts.points[parts.boundary]
    pts = np.vstack([sol.points, bnd])
    tri = masked_triangulation(pts, dom)
    live = tri.triangles[~tri.mask]
    assert tri.mask.sum() > 0  # triangles across the holes are masked
    assert dom.distance(pts[live].mean(axis=1)).min() > -1e-12
    # no live triangle covers a hole's centre
    finder = tri.get_trifinder()
    assert all(finder(cx, cy) == -1 for cx, cy, _ in HOLES)
    out = plot_solution(tmp_path / "u.png", sol.points, sol.u, dom, exact=sol.exact,
                        boundary=(bnd, prob.boundary_values(bnd)), title="plate")
    data = (tmp_path / "u.png").read_bytes()
    assert out == str(tmp_path / "u.png") and data[:8] == b"\x89PNG\r\n\x1a\n"
    assert sorted(p.name for p in tmp_path.iterdir() if p.suffix == ".png") == ["u.png"]
    with pytest.raises(ValueError, match=r"plot: 1500 points but 3 values of u"):
        plot_solution(tmp_path / "v.png", sol.points, sol.u[:3], dom)
