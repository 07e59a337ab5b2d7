"""Boundary tags and outward normals (issue 19): on every domain, in files, on particles
(1 and 2 ranks, through the partition and the halo) and in the VTU output."""

from __future__ import annotations

import meshio
import numpy as np
import pytest
from conftest import run_mpi_json

from sphpetsc.geometry.polygon import LSHAPE_TAGS, LShape, Polygon
from sphpetsc.geometry.protocol import boundary_info, boundary_tags
from sphpetsc.geometry.readers import read_mesh_geometry, read_polygon_file
from sphpetsc.geometry.shapes import Annulus, Disk, Rectangle, UnitSquare
from sphpetsc.io.output import particle_point_data, read_solution, write_solution
from sphpetsc.particles.arrays import from_arrays
from sphpetsc.particles.files import read_particles
from sphpetsc.particles.layouts import generate

PLATE = Rectangle(0, 0, 2, 1).to_polygon() - Disk(0.5, 0.5, 0.2) - Disk(1.4, 0.5, 0.25)

DOMAINS = {
    "square": (UnitSquare(), ("left", "right", "bottom", "top")),
    "rectangle": (Rectangle(-1, 0, 2, 0.5), ("left", "right", "bottom", "top")),
    "disk": (Disk(0.2, -0.1, 0.7), ("boundary",)),
    "annulus": (Annulus(0, 0, 0.3, 1), ("inner", "outer")),
    "lshape": (LShape(), LSHAPE_TAGS),
    "plate": (PLATE, ("outer", "hole1", "hole2")),
}


def _check_outward(dom, pts, normals, eps=1e-6):
    """Unit length; a step ε outside along n leaves D, a step inside enters it."""
    assert normals.shape == pts.shape
    assert np.abs(np.linalg.norm(normals, axis=1) - 1).max() < 1e-14
    assert np.all(dom.distance(pts + eps * normals) < 0)
    assert np.all(dom.distance(pts - eps * normals) > 0)


@pytest.mark.parametrize("name", DOMAINS)
def test_every_domain_has_tags_and_outward_unit_normals(name):
    dom, tags = DOMAINS[name]
    assert boundary_tags(dom) == tags
    pts = dom.boundary_points(0.05)
    info = boundary_info(dom, pts)
    assert info.tags.dtype == np.int16 and info.tags.shape == (len(pts),)
    assert set(np.unique(info.tags)) == set(range(len(tags)))  # every tag is sampled
    _check_outward(dom, pts, info.normals)
    # the same points through the rank blocks get the same tags and normals
    n = dom.boundary_count(0.05)
    half = boundary_info(dom, dom.boundary_block(0.05, n // 3, n))
    assert np.array_equal(half.tags, info.tags[n // 3:])
    assert np.array_equal(half.normals, info.normals[n // 3:])


def test_analytic_normals():
    disk = Disk(1.0, 2.0, 0.5)
    p = disk.boundary_points(0.01)
    t = np.arctan2(p[:, 1] - 2, p[:, 0] - 1)
    assert np.abs(boundary_info(disk, p).normals - np.column_stack([np.cos(t), np.sin(t)])
                  ).max() < 1e-15
    ann = Annulus(0, 0, 0.4, 1.0)
    p = ann.boundary_points(0.02)
    info = boundary_info(ann, p)
    r = np.hypot(*p.T)
    inner = info.tags == 0
    assert np.allclose(r[inner], 0.4) and np.allclose(r[~inner], 1.0)
    assert np.allclose(info.normals[inner], -p[inner] / 0.4, atol=1e-15)
    assert np.allclose(info.normals[~inner], p[~inner], atol=1e-15)
    sq = Rectangle(0, 0, 2, 1)
    p = sq.boundary_points(0.1)
    info = boundary_info(sq, p)
    side = info.corner_tags < 0
    expect = {0: (-1, 0), 1: (1, 0), 2: (0, -1), 3: (0, 1)}
    for k, n in expect.items():
        sel = side & (info.tags == k)
        assert sel.sum() >= 9 and np.array_equal(info.normals[sel],
                                                 np.tile(n, (sel.sum(), 1)))
    assert np.all(p[info.tags == 0, 0] == 0) and np.all(p[info.tags == 3, 1] == 1)


def test_corner_rule_on_the_square():
    """A corner takes the side leaving it counter-clockwise, the arriving side as corner
    tag, and the bisector normal."""
    sq = UnitSquare()
    corners = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], dtype=float)
    info = boundary_info(sq, corners)
    names = boundary_tags(sq)
    assert [names[t] for t in info.tags] == ["bottom", "right", "top", "left"]
    assert [names[t] for t in info.corner_tags] == ["left", "bottom", "right", "top"]
    s = np.sqrt(0.5)
    assert np.allclose(info.normals, [[-s, -s], [s, -s], [s, s], [-s, s]], atol=1e-16)
    # the generated set has exactly these four corner particles
    p = generate(sq, 400, "halton")
    assert (p.corner_tags >= 0).sum() == 4
    assert (p.corner_tags[~p.boundary] == -1).all() and (p.tags[~p.boundary] == -1).all()


def test_lshape_edges_and_its_reentrant_corner():
    dom = LShape()
    pts = np.array([[-0.5, -1], [0, -0.5], [0.5, 0], [1, 0.5], [0, 1], [-1, 0], [0, 0]])
    info = boundary_info(dom, pts)
    assert [LSHAPE_TAGS[t] for t in info.tags[:6]] == list(LSHAPE_TAGS)
    assert np.allclose(info.normals[:6], [[0, -1], [1, 0], [0, -1], [1, 0], [0, 1], [-1, 0]])
    # the re-entrant corner: the leaving edge y = 0, the bisector points into the notch
    assert LSHAPE_TAGS[info.tags[6]] == "inner_horizontal"
    assert LSHAPE_TAGS[info.corner_tags[6]] == "inner_vertical"
    assert np.allclose(info.normals[6], [np.sqrt(0.5), -np.sqrt(0.5)])
    _check_outward(dom, pts, info.normals)


def test_user_points_on_the_boundary_are_classified_like_sampled_ones():
    rng = np.random.default_rng(3)
    for name in ("lshape", "plate", "annulus"):
        dom, _ = DOMAINS[name]
        x0, y0, x1, y1 = dom.bounds
        q = dom.project(rng.uniform((x0, y0), (x1, y1), size=(300, 2)))
        info = boundary_info(dom, q)
        _check_outward(dom, q, info.normals)
        # each point's tag is the tag of the nearest sampled point on the same part
        ref = dom.boundary_points(0.002)
        rinfo = boundary_info(dom, ref)
        near = np.argmin(((q[:, None] - ref[None]) ** 2).sum(-1), axis=1)
        ok = (info.tags == rinfo.tags[near]) | (info.corner_tags >= 0)
        assert ok.mean() > 0.98


def test_polygon_names_per_loop_and_per_edge():
    square = [(0, 0), (1, 0), (1, 1), (0, 1)]
    hole = [(0.4, 0.4), (0.6, 0.4), (0.5, 0.6)]
    p = Polygon(square, [hole], names=["wall", "cylinder"])
    assert boundary_tags(p) == ("wall", "cylinder")
    # per edge, given clockwise (so reversed inside) and with a repeated vertex
    cw = [(0, 0), (0, 1), (0, 1), (1, 1), (1, 0)]
    q = Polygon(cw, names=[["west", "dup", "north", "east", "south"]])
    assert set(boundary_tags(q)) == {"west", "north", "east", "south"}
    mids = np.array([[0, 0.5], [0.5, 1], [1, 0.5], [0.5, 0]])
    info = boundary_info(q, mids)
    assert [boundary_tags(q)[t] for t in info.tags] == ["west", "north", "east", "south"]
    assert np.allclose(info.normals, [[-1, 0], [0, 1], [1, 0], [0, -1]])
    # defaults by loop; a hole's normal points into the hole
    d = Polygon(square, [hole])
    assert boundary_tags(d) == ("outer", "hole1")
    hp = np.array([[0.5, 0.4]])
    hi = boundary_info(d, hp)
    assert hi.tags[0] == 1 and np.allclose(hi.normals, [[0, 1]])


@pytest.mark.parametrize("names,msg", [
    (["a:b"], "without ':'"),
    (["all"], "reserved"),
    ([""], "non-empty"),
    (["a", "b"], "one entry per loop"),
    ([["a", "b"]], "2 edge name"),
])
def test_bad_polygon_names(names, msg):
    with pytest.raises(ValueError, match=msg) as exc:
        Polygon([(0, 0), (1, 0), (1, 1), (0, 1)], names=names)
    assert "\n" not in str(exc.value)


def test_polygon_file_names(tmp_path):
    path = tmp_path / "plate.txt"
    path.write_text("# a plate with two holes\n# hull\n0 0\n2 0\n2 1\n0 1\n\n"
                    "# left_hole\n0.3 0.3\n0.6 0.3\n0.6 0.6\n\n0.9 0.3\n1.2 0.3\n1.2 0.6\n")
    dom = read_polygon_file(path)
    assert boundary_tags(dom) == ("hull", "left_hole", "hole2")
    # a comment of several words names nothing, and the file without names keeps defaults
    plain = tmp_path / "plain.txt"
    plain.write_text("# outer boundary first\n0 0\n1 0\n1 1\n0 1\n")
    assert boundary_tags(read_polygon_file(plain)) == ("outer",)
    # the largest loop is the outer one, wherever it is in the file: its name follows it
    swap = tmp_path / "swap.txt"
    swap.write_text("# inner\n0.3 0.3\n0.6 0.3\n0.6 0.6\n\n# box\n0 0\n2 0\n2 1\n0 1\n")
    dom = read_polygon_file(swap)
    assert boundary_tags(dom) == ("box", "inner")
    bad = tmp_path / "bad.txt"
    bad.write_text("# all\n0 0\n1 0\n1 1\n")
    with pytest.raises(ValueError, match=r"bad\.txt: the loop name 'all' is reserved"):
        read_polygon_file(bad)


def _square_mesh_with_groups(path, named=True):
    """A four-triangle mesh of the unit square with three of its boundary lines in
    physical groups: inflow (x = 0) and wall (y = 0 and y = 1); x = 1 is in none."""
    pts = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0.5, 0.5, 0]], dtype=float)
    tri = np.array([[0, 1, 4], [1, 2, 4], [2, 3, 4], [3, 0, 4]])
    lines = np.array([[3, 0], [0, 1], [2, 3]])  # x = 0, y = 0, y = 1
    cells = [("line", lines), ("triangle", tri)]
    cell_data = {"gmsh:physical": [np.array([1, 2, 2]), np.array([3, 3, 3, 3])],
                 "gmsh:geometrical": [np.array([1, 2, 3]), np.array([1, 1, 1, 1])]}
    field_data = ({"inflow": np.array([1, 1]), "wall": np.array([2, 1]),
                   "plate": np.array([3, 2])} if named else {})
    meshio.write(path, meshio.Mesh(pts, cells, cell_data=cell_data, field_data=field_data),
                 file_format="gmsh22", binary=False)
    return path


def test_gmsh_physical_names(tmp_path):
    dom = read_mesh_geometry(_square_mesh_with_groups(tmp_path / "sq.msh"))
    names = boundary_tags(dom)
    assert set(names) == {"inflow", "wall", "outer"}  # x = 1 is in no group: its loop
    mids = np.array([[0, 0.5], [0.5, 0], [0.5, 1], [1, 0.5]])
    info = boundary_info(dom, mids)
    assert [names[t] for t in info.tags] == ["inflow", "wall", "wall", "outer"]
    assert np.allclose(info.normals, [[-1, 0], [0, -1], [0, 1], [1, 0]])
    # (0, 0): leaving edge y = 0 (wall), arriving x = 0 (inflow)
    c = boundary_info(dom, np.array([[0.0, 0.0]]))
    assert names[c.tags[0]] == "wall" and names[c.corner_tags[0]] == "inflow"
    # unnamed physical groups are called by their number
    dom2 = read_mesh_geometry(_square_mesh_with_groups(tmp_path / "sq2.msh", named=False))
    assert set(boundary_tags(dom2)) == {"1", "2", "outer"}
    # a mesh without physical groups: loops
    m = meshio.read(tmp_path / "sq.msh")
    meshio.write(tmp_path / "sq.vtu", meshio.Mesh(m.points, m.cells))
    assert boundary_tags(read_mesh_geometry(tmp_path / "sq.vtu")) == ("outer",)


class _Ellipse:
    """A domain with only the Domain protocol (no tags of its own)."""

    bounds = (-2.0, -1.0, 2.0, 1.0)
    area = float(np.pi * 2)
    perimeter = 9.688448

    def distance(self, points):
        p = np.asarray(points, dtype=float)
        return 1 - np.hypot(p[:, 0] / 2, p[:, 1])  # not a true distance: fine here

    def project(self, points):
        p = np.asarray(points, dtype=float)
        t = np.arctan2(p[:, 1], p[:, 0] / 2)
        return np.column_stack([2 * np.cos(t), np.sin(t)])

    def boundary_points(self, spacing):
        t = np.linspace(0, 2 * np.pi, max(8, int(9.7 / spacing)), endpoint=False)
        return np.column_stack([2 * np.cos(t), np.sin(t)])


def test_a_protocol_only_domain_gets_one_tag_and_numerical_normals():
    dom = _Ellipse()
    pts = dom.boundary_points(0.1)
    info = boundary_info(dom, pts)
    assert boundary_tags(dom) == ("boundary",) and np.all(info.tags == 0)
    t = np.arctan2(pts[:, 1], pts[:, 0] / 2)
    exact = np.column_stack([np.cos(t), 2 * np.sin(t)])
    exact /= np.linalg.norm(exact, axis=1, keepdims=True)
    assert np.abs(info.normals - exact).max() < 1e-6


# ---------------------------------------------------------------------------- particles


@pytest.mark.parametrize("name", DOMAINS)
@pytest.mark.parametrize("layout", ["halton", "grid"])
def test_generated_particles_carry_tags(name, layout):
    dom, tags = DOMAINS[name]
    p = generate(dom, 600, layout, seed=2)
    assert p.tag_names == tags
    assert p.tags.shape == (len(p),) and p.normals.shape == (len(p), 2)
    info = boundary_info(dom, p.points[p.boundary])
    assert np.array_equal(p.boundary_tag_ids, info.tags)
    assert np.array_equal(p.boundary_normals, info.normals)
    assert np.all(p.normals[~p.boundary] == 0)
    assert p.tag_mask("all").sum() == p.n_boundary
    assert sum(p.tag_mask(t).sum() for t in tags) == p.n_boundary
    # the parts of a split carry the whole set's tags, by id
    parts = [generate(dom, 600, layout, seed=2, part=(r, 3)) for r in range(3)]
    ids = np.concatenate([q.ids for q in parts])
    order = np.argsort(ids)
    assert np.array_equal(ids[order], np.sort(p.ids))
    ref = np.argsort(p.ids)
    assert np.array_equal(np.concatenate([q.tags for q in parts])[order], p.tags[ref])
    assert np.array_equal(np.concatenate([q.normals for q in parts])[order], p.normals[ref])
    sub = p.take(p.boundary)
    assert np.array_equal(sub.tags, p.boundary_tag_ids) and len(sub.normals) == len(sub)


def test_graded_particles_carry_tags():
    p = generate(LShape(), 800, "halton", density=lambda q: 0.2 + 0.8 * np.exp(
        -np.hypot(*q.T)))
    info = boundary_info(LShape(), p.points[p.boundary])
    assert np.array_equal(p.boundary_tag_ids, info.tags)
    assert set(np.unique(p.boundary_tag_ids)) == set(range(6))


def test_unknown_tag_names_the_domain_tags():
    p = generate(UnitSquare(), 100)
    with pytest.raises(ValueError, match="unknown boundary tag 'side'; this domain's tags "
                                         "are all, left, right, bottom, top"):
        p.tag_mask("side")


def test_from_arrays_tags_normals_and_dirichlet():
    dom = UnitSquare()
    ref = generate(dom, 300, seed=4)
    inner, bnd = ref.interior, ref.points[ref.boundary]
    p = from_arrays(dom, inner, bnd)
    assert np.array_equal(p.boundary_tag_ids, ref.boundary_tag_ids)
    assert np.array_equal(p.boundary_normals, ref.boundary_normals)
    names = np.array([ref.tag_names[t] for t in ref.boundary_tag_ids])
    q = from_arrays(dom, inner, bnd, tags=names, normals=ref.boundary_normals)
    assert np.array_equal(q.boundary_tag_ids, ref.boundary_tag_ids)
    assert np.all(q.corner_tags == -1)  # given tags: the user decides, no corner tags
    # a free surface: the interior particles above y = 0.9 held at 0, one at 2
    mask = inner[:, 1] > 0.9
    r = from_arrays(dom, inner, bnd, dirichlet=mask, values=0.0)
    assert r.dirichlet.sum() == mask.sum() and not r.dirichlet[r.boundary].any()
    assert np.all(r.dirichlet_values[r.dirichlet] == 0)
    assert np.all(np.isnan(r.dirichlet_values[~r.dirichlet]))
    full = np.concatenate([mask, np.ones(len(bnd), dtype=bool)])
    s = from_arrays(dom, inner, bnd, dirichlet=full,
                    values=np.arange(full.sum(), dtype=float))
    assert s.dirichlet[s.boundary].all()
    assert np.array_equal(s.dirichlet_values[s.dirichlet], np.arange(full.sum()))
    t = from_arrays(dom, inner, bnd, dirichlet=mask)  # values: the problem's g
    assert np.all(np.isnan(t.dirichlet_values))


@pytest.mark.parametrize("kwargs,msg", [
    ({"tags": ["left"]}, r"tags must have one entry per boundary particle"),
    ({"tags": "WRONG"}, r"unknown boundary tag 'side' in tags; this domain's tags are all, "
                        r"left, right, bottom, top"),
    ({"tags": "IDS"}, r"tag id 7 is out of range: this domain has 4 tag"),
    ({"normals": "LONG"}, r"normals must be unit vectors: normal 0 has length 2"),
    ({"normals": np.zeros((3, 2))}, r"normals must have shape"),
    ({"dirichlet": np.ones(5, dtype=bool)}, r"dirichlet must be a mask of length"),
    ({"dirichlet": "TWO"}, r"dirichlet must be a mask of booleans"),
    ({"values": 1.0}, r"values= are the values of particles flagged dirichlet="),
    ({"dirichlet": "MASK", "values": np.ones(3)}, r"values must be one number"),
    ({"dirichlet": "MASK", "values": np.inf}, r"must be finite"),
])
def test_bad_from_arrays_tags(kwargs, msg):
    dom = UnitSquare()
    ref = generate(dom, 100, seed=1)
    inner, bnd = ref.interior, ref.points[ref.boundary]
    m = len(bnd)
    subst = {"WRONG": np.array(["side"] * m), "IDS": np.full(m, 7),
             "LONG": 2 * ref.boundary_normals, "TWO": np.full(len(inner), 2),
             "MASK": inner[:, 0] < 0.5}
    kwargs = {k: subst.get(v, v) if isinstance(v, str) else v for k, v in kwargs.items()}
    with pytest.raises(ValueError, match=msg) as exc:
        from_arrays(dom, inner, bnd, **kwargs)
    assert "\n" not in str(exc.value)
    with pytest.raises(ValueError, match="pass boundary= too"):
        from_arrays(dom, inner, tags=np.zeros(3))


# ---------------------------------------------------------------------------- files


def test_particle_table_header_decides(tmp_path):
    dom = UnitSquare()
    ref = generate(dom, 200, seed=6)
    pts = ref.points
    flag = ref.boundary.astype(float)
    free = (pts[:, 1] > 0.8) & ~ref.boundary
    # columns in any order, named by the header
    tab = np.column_stack([flag, pts[:, 1], pts[:, 0], free.astype(float)])
    path = tmp_path / "p.csv"
    np.savetxt(path, tab, delimiter=",", header="boundary,y,x,dirichlet", comments="")
    p = read_particles(path, domain=dom)
    assert p.n_interior == 200 and p.n_boundary == ref.n_boundary
    assert np.array_equal(p.interior, ref.interior)
    assert p.dirichlet.sum() == free.sum() and np.all(np.isnan(p.dirichlet_values))
    assert np.array_equal(p.boundary_tag_ids, ref.boundary_tag_ids)
    # values for the flagged ones
    tab = np.column_stack([pts, flag, free, np.where(free, 3.5, np.nan)])
    np.savetxt(path, tab, delimiter=",", header="x,y,boundary,dirichlet,value", comments="")
    p = read_particles(path, domain=dom)
    assert np.all(p.dirichlet_values[p.dirichlet] == 3.5)
    # a structured .npy names its columns too
    rec = np.zeros(len(pts), dtype=[("x", float), ("y", float), ("boundary", float)])
    rec["x"], rec["y"], rec["boundary"] = pts[:, 0], pts[:, 1], flag
    np.save(tmp_path / "s.npy", rec)
    assert read_particles(tmp_path / "s.npy", domain=dom).n_boundary == ref.n_boundary
    # a meshio point field
    m = meshio.Mesh(np.column_stack([pts, np.zeros(len(pts))]),
                    [("vertex", np.arange(len(pts))[:, None])],
                    point_data={"boundary": flag, "dirichlet": free.astype(float)})
    meshio.write(tmp_path / "p.vtu", m)
    assert read_particles(tmp_path / "p.vtu", domain=dom).dirichlet.sum() == free.sum()


@pytest.mark.parametrize("header,rows,msg", [
    ("x,y,z", [[0.5, 0.5, 0.0]], r"q\.csv: has a z column: 3D particle files need a 3D "
                                 r"domain"),
    ("x,y,u", [[0.5, 0.5, 1.0]], r"q\.csv: unknown column 'u' in the header; the columns "
                                 r"are x, y, z, boundary, dirichlet, value"),
    ("x,x,y", [[0.5, 0.5, 0.5]], r"q\.csv: the header names column 'x' twice"),
    ("x,boundary", [[0.5, 0.0]], r"q\.csv: the header x, boundary lacks x or y"),
    ("x,y,value", [[0.5, 0.5, 1.0]], r"q\.csv: has values but no dirichlet flags"),
    ("x,y,dirichlet", [[0.5, 0.5, 2.0]], r"q\.csv: the dirichlet flag must be 0 or 1, "
                                         r"found 2"),
    ("x,y,boundary", [[0.5, 0.5, 0.0, 1.0]], r"q\.csv: holds an array of shape \(1, 4\); "
                                             r"the header names 3 columns"),
])
def test_bad_particle_table_headers(tmp_path, header, rows, msg):
    path = tmp_path / "q.csv"
    np.savetxt(path, np.array(rows), delimiter=",", header=header, comments="")
    with pytest.raises(ValueError, match=msg) as exc:
        read_particles(path, domain=UnitSquare())
    assert "\n" not in str(exc.value)


# ---------------------------------------------------------------------------- output


def test_vtu_carries_tags_and_normals(tmp_path):
    p = generate(Annulus(0, 0, 0.3, 1), 300)
    data = {"id": p.ids, **particle_point_data(p)}
    path = write_solution(tmp_path / "t.vtu", p.points, data)
    m = meshio.read(path)
    assert m.point_data["normal"].shape == (len(p), 3)
    assert np.array_equal(m.point_data["normal"][:, :2], p.normals)
    assert np.all(m.point_data["normal"][:, 2] == 0)
    assert np.array_equal(m.point_data["tag"], p.tags) and m.point_data["tag"].dtype == np.int16
    _, back = read_solution(path)
    assert np.array_equal(back["corner_tag"], p.corner_tags)
    # a one-piece pvtu: the index declares 3 components
    pv = write_solution(tmp_path / "t.pvtu", p.points, data)
    assert 'Name="normal" NumberOfComponents="3"' in pv.read_text()
    _, back = read_solution(pv)
    assert np.array_equal(back["normal"][:, :2], p.normals)


# ---------------------------------------------------------------------------- ranks


@pytest.mark.mpi
@pytest.mark.parametrize("ranks", [1, 2])
def test_tags_survive_partition_and_halo(tmp_path, ranks):
    for rank, checks in enumerate(run_mpi_json(ranks, "tags_partition_halo", timeout=180,
                                               cwd=tmp_path)):
        assert all(checks.values()), (rank, [k for k, ok in checks.items() if not ok])
    name = "solution.vtu" if ranks == 1 else "solution.pvtu"
    _, data = read_solution(tmp_path / "out" / name)
    ref = generate(LShape(), 900, "halton", seed=3)
    order = np.argsort(data["id"])
    assert np.array_equal(data["id"][order], ref.ids)
    assert np.array_equal(data["tag"][order], ref.tags)
    assert np.array_equal(data["normal"][order][:, :2], ref.normals)


def test_commented_headers_and_comments(tmp_path):
    dom = UnitSquare()
    ref = generate(dom, 100, seed=2)
    tab = np.column_stack([ref.points, ref.boundary])
    path = tmp_path / "c.csv"
    np.savetxt(path, tab[:, [1, 0, 2]], delimiter=",", header="y,x,boundary")  # "# y,x,…"
    p = read_particles(path, domain=dom)
    assert np.array_equal(p.interior, ref.interior)
    path.write_text("# my own particles\n" + "\n".join(f"{a!r},{b!r},{int(c)}"
                                                      for a, b, c in tab) + "\n")
    assert read_particles(path, domain=dom).n_boundary == ref.n_boundary
