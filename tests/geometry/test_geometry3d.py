"""3D geometry (sphpetsc.geometry): solids, their boundary samples, the 3D layouts and
surface meshes (inside, distance, projection, checks, sampling, files and tags)."""

import numpy as np
import pytest

from sphpetsc.geometry.solids import Ball, Box, Cylinder, Shell
from sphpetsc.geometry.surface import SurfaceMesh, read_surface
from sphpetsc.particles.layouts3d import generate


def box_mesh(n: int = 1, lo=(0.0, 0.0, 0.0), hi=(1.0, 1.0, 1.0)):
    """The surface of a box as 12 n² outward triangles."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    verts, faces = [], []
    t = np.linspace(0.0, 1.0, n + 1)
    for axis in range(3):
        for upper in (False, True):
            a, b = [k for k in range(3) if k != axis]
            uu, vv = np.meshgrid(t, t, indexing="ij")
            p = np.zeros((n + 1, n + 1, 3))
            p[..., axis] = hi[axis] if upper else lo[axis]
            p[..., a] = lo[a] + uu * (hi[a] - lo[a])
            p[..., b] = lo[b] + vv * (hi[b] - lo[b])
            base = sum(len(v) for v in verts)
            verts.append(p.reshape(-1, 3))
            idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1) + base
            q = np.stack([idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]], -1)
            q = q.reshape(-1, 4)
            tri = np.vstack([q[:, [0, 1, 2]], q[:, [0, 2, 3]]])
            # (a, b, axis) right-handed when axis is 0 or 2 (x: y,z; z: x,y), not for y
            outward = upper == (axis != 1)
            faces.append(tri if outward else tri[:, ::-1])
    return np.vstack(verts), np.vstack(faces)


# ---------------------------------------------------------------------------- solids


def test_box_boundary_lattice_faces_and_normals():
    b = Box(0, 0, 0, 2, 1, 1)
    s = b.boundary_sample(0.25)
    nx, ny, nz = b.counts(0.25)
    assert (nx, ny, nz) == (8, 4, 4)
    assert len(s.points) == b.boundary_count(0.25) == (nx + 1) * (ny + 1) * (nz + 1) - (
        nx - 1) * (ny - 1) * (nz - 1)
    assert len(np.unique(s.points.round(12), axis=0)) == len(s.points)
    assert np.abs(b.distance(s.points)).max() == 0.0
    assert sorted(s.tags) == sorted(b.tags())
    assert np.all(s.points[s.tags["x1"], 0] == 2.0)
    assert np.allclose(s.normals[s.tags["z0"]], [0, 0, -1])
    assert np.allclose(np.linalg.norm(s.normals, axis=1), 1.0)
    assert np.array_equal(b.boundary_block(0.25, 17, 101), s.points[17:101])
    with pytest.raises(ValueError, match="zero volume"):
        Box(0, 0, 0, 1, 0, 1)


@pytest.mark.parametrize("solid", [Box(), Ball(0.1, 0.2, 0.3, 0.7), Shell(0, 0, 0, 0.4, 1.0),
                                   Cylinder(0, 0, 0.5, 0, 2), Box() - Ball(0.5, 0.5, 0.5, 0.3),
                                   Ball() | Ball(1, 0, 0, 1)])
def test_solid_protocol(solid):
    rng = np.random.default_rng(0)
    lo, hi = np.array(solid.bounds[:3]), np.array(solid.bounds[3:])
    p = lo + rng.random((3000, 3)) * (hi - lo)
    d = solid.distance(p)
    assert np.array_equal(solid.inside(p), d > 0)
    s = solid.boundary_sample(0.1)
    assert np.abs(solid.distance(s.points)).max() < 1e-12
    assert len(s.tags["all"]) == len(s.points) == solid.boundary_count(0.1)
    # outward normals: a small step along n leaves D (away from edges and rims)
    out = solid.distance(s.points + 1e-6 * s.normals)
    assert np.mean(out < 0) > 0.99
    # volume: against the fraction of box points inside
    assert abs(solid.volume - np.mean(d > 0) * np.prod(hi - lo)) < 0.05 * solid.volume
    if not hasattr(solid, "a"):  # the composites' projection is a bound (module doc)
        q = solid.project(p)
        assert np.abs(solid.distance(q)).max() < 1e-12
        assert np.allclose(np.linalg.norm(p - q, axis=1), np.abs(d), atol=1e-12)


def test_shell_inner_normals_point_to_the_centre():
    s = Shell(1, 1, 1, 0.5, 1).boundary_sample(0.2)
    inner = s.tags["inner"]
    assert np.allclose(s.points[inner] + 0.5 * s.normals[inner], [1, 1, 1])


def test_difference_tags():
    d = Box() - Ball(0.5, 0.5, 0.5, 0.3)
    s = d.boundary_sample(0.05)
    hole = s.tags["hole.boundary"]
    assert len(hole) > 0
    assert np.allclose(np.linalg.norm(s.points[hole] - 0.5, axis=1), 0.3)
    assert abs(d.volume - (1 - 4 / 3 * np.pi * 0.027)) < 1e-3


# ---------------------------------------------------------------------------- layouts


@pytest.mark.parametrize("layout", ["halton", "grid", "jitter"])
@pytest.mark.parametrize("solid", [Box(), Ball(), Shell()])
def test_layouts_exact_count_and_rank_invariance(layout, solid):
    n = 1500
    whole = generate(solid, n, layout, seed=3)
    assert whole.n_interior == n and int((~whole.boundary).sum()) == n
    assert np.all(solid.distance(whole.interior) > 0)
    parts = [generate(solid, n, layout, seed=3, part=(r, 3)) for r in range(3)]
    ids = np.concatenate([p.ids for p in parts])
    pts = np.vstack([p.points for p in parts])
    assert np.array_equal(np.sort(ids), np.sort(whole.ids))
    assert np.array_equal(pts[np.argsort(ids)], whole.points[np.argsort(whole.ids)])
    assert whole.n_boundary == solid.boundary_count(whole.spacing)


def test_grid_in_the_unit_cube_is_the_lattice():
    p = generate(Box(), 512, "grid")
    assert abs(p.spacing - 1 / 8) < 1e-12
    assert np.allclose(np.sort(np.unique(p.interior[:, 0])), (np.arange(8) + 0.5) / 8)


def test_generate_rejects_2d_domains():
    from sphpetsc.geometry.shapes import UnitSquare

    with pytest.raises(ValueError, match="3D domain"):
        generate(UnitSquare(), 100)


# ---------------------------------------------------------------------------- surfaces


def test_box_mesh_distance_inside_projection_match_the_box():
    v, f = box_mesh(3)
    mesh = SurfaceMesh(v, f)
    box = Box()
    assert not mesh.repaired
    assert abs(mesh.volume - 1.0) < 1e-12 and abs(mesh.surface_area - 6.0) < 1e-12
    rng = np.random.default_rng(1)
    p = rng.uniform(-0.5, 1.5, (20000, 3))
    assert np.allclose(mesh.distance(p), box.distance(p), atol=1e-12)
    q = mesh.project(p)
    assert np.abs(box.distance(q)).max() < 1e-12
    # near-degenerate queries: just off faces, edges and vertices, and on them
    eps = 1e-9
    hard = np.array([[0.5, 0.5, 1 + eps], [0.5, 0.5, 1 - eps], [1 + eps, 1 + eps, 0.5],
                     [1 - eps, 1 - eps, 0.5], [1 + eps, 1 + eps, 1 + eps],
                     [1 - eps, 1 - eps, 1 - eps], [1 / 3, 1 / 3, 1 + eps],
                     [0.5, 0.5, 1.0], [1.0, 1.0, 1.0]])
    assert mesh.inside(hard).tolist() == [False, True, False, True, False, True, False,
                                          False, False]


def test_surface_checks_one_line_each():
    v, f = box_mesh(2)
    with pytest.raises(ValueError, match="open"):
        SurfaceMesh(v, f[1:])
    g = f.copy()
    g[0] = g[0, ::-1]
    with pytest.raises(ValueError, match="inconsistent orientation"):
        SurfaceMesh(v, g)
    with pytest.warns(UserWarning, match="faced inward"):
        flipped = SurfaceMesh(v, f[:, ::-1])
    assert flipped.repaired and abs(flipped.volume - 1.0) < 1e-12
    assert flipped.inside([[0.5, 0.5, 0.5]])[0]
    # two closed boxes that overlap: each is watertight, together they cross
    v2, f2 = box_mesh(2, (0.3, 0.35, 0.4), (1.3, 1.35, 1.4))
    with pytest.raises(ValueError, match="intersects itself"):
        SurfaceMesh(np.vstack([v, v2]), np.vstack([f, f2 + len(v)]))
    # two disjoint boxes are a valid domain
    v3, f3 = box_mesh(2, (2, 0, 0), (3, 1, 1))
    two = SurfaceMesh(np.vstack([v, v3]), np.vstack([f, f3 + len(v)]))
    assert two.inside([[0.5, 0.5, 0.5], [2.5, 0.5, 0.5], [1.5, 0.5, 0.5]]).tolist() == [
        True, True, False]


def test_surface_sampling_spacing_and_normals():
    v, f = box_mesh(4)
    mesh = SurfaceMesh(v, f)
    s = mesh.boundary_sample(0.05)
    assert 0.75 < len(s.points) * 0.05**2 / 6.0 < 1.3
    from scipy.spatial import cKDTree

    d, _ = cKDTree(s.points).query(s.points, k=2)
    assert d[:, 1].min() >= 0.72 * 0.05 * (1 - 1e-9)
    assert np.abs(mesh.distance(s.points)).max() < 1e-12
    assert np.mean(mesh.distance(s.points + 1e-6 * s.normals) < 0) > 0.99
    assert mesh.boundary_count(0.05) == len(s.points)
    # particles fill a mesh domain
    p = generate(mesh, 800, "halton")
    assert p.n_interior == 800 and np.all(Box().distance(p.interior) > 0)


def test_read_stl_and_gmsh_physical_names(tmp_path):
    import meshio

    v, f = box_mesh(2)
    stl = tmp_path / "box.stl"
    meshio.write(stl, meshio.Mesh(v, [("triangle", f)]))
    mesh = read_surface(str(stl))
    assert abs(mesh.volume - 1.0) < 1e-6 and mesh.tags() == ("boundary", "all")
    # gmsh: the bottom face (z = 0) is physical surface 1 'bottom', the rest 'walls'
    bottom = np.all(np.isclose(v[f][:, :, 2], 0.0), axis=1)
    phys = np.where(bottom, 1, 2)
    msh = meshio.Mesh(v, [("triangle", f)],
                      cell_data={"gmsh:physical": [phys], "gmsh:geometrical": [phys]},
                      field_data={"bottom": np.array([1, 2]), "walls": np.array([2, 2])})
    path = tmp_path / "box.msh"
    meshio.write(path, msh, file_format="gmsh22", binary=False)
    g = read_surface(str(path))
    assert set(g.tags()) == {"bottom", "walls", "all"}
    s = g.boundary_sample(0.1)
    assert np.allclose(s.points[s.tags["bottom"], 2], 0.0)
    with pytest.raises(ValueError, match="cannot read surface"):
        read_surface(str(tmp_path / "missing.stl"))


def test_inside_near_vertices_and_edges_matches_winding_numbers():
    """Queries 1e-12 … 1e-3 from vertices, edge midpoints and face centres of a torus:
    the pseudonormal sign agrees with the exact generalised winding number (libigl)."""
    igl = pytest.importorskip("igl")
    from sphpetsc.geometry.surface import torus

    v, f = torus(1.0, 0.35, 40, 16)
    mesh = SurfaceMesh(v, f)
    base = np.vstack([mesh.vertices, mesh.vertices[mesh.faces[:, :2]].mean(axis=1),
                      mesh.vertices[mesh.faces].mean(axis=1)])
    rng = np.random.default_rng(0)
    for eps in (1e-3, 1e-9, 1e-12):
        d = rng.normal(size=base.shape)
        q = base + eps * d / np.linalg.norm(d, axis=1, keepdims=True)
        w = igl.winding_number(mesh.vertices, mesh.faces, q)
        assert np.all(np.abs(w - 0.5) > 0.25)
        assert np.array_equal(mesh.inside(q), w > 0.5)


# ---------------------------------------------------------------------------- tags, normals


def _on_each_tag_once(sample) -> bool:
    count = np.zeros(len(sample.points), dtype=int)
    for name, idx in sample.tags.items():
        if name != "all":
            count[idx] += 1
    return bool(np.all(count == 1)) and len(sample.tags["all"]) == len(sample.points)


def test_box_tags_at_faces_edges_and_corners():
    b = Box(0, 0, 0, 2, 1, 1)
    assert b.boundary_tags() == ("x0", "x1", "y0", "y1", "z0", "z1")
    pts = np.array([[0, 0.5, 0.5], [2, 0.5, 0.5], [1, 0, 0.5], [1, 0.5, 1],  # faces
                    [0, 0, 0.5], [1, 1, 0], [2, 0.5, 1],  # edges
                    [0, 0, 0], [2, 1, 1]])  # corners
    info = b.boundary_info(pts)
    names = np.array((*b.boundary_tags(), "-"))
    assert names[info.tags].tolist() == ["x0", "x1", "y0", "z1", "x0", "y1", "x1", "x0", "x1"]
    assert names[info.corner_tags].tolist() == ["-", "-", "-", "-", "y0", "z0", "z1", "y0",
                                                "y1"]
    r2, r3 = 1 / np.sqrt(2), 1 / np.sqrt(3)
    assert np.allclose(info.normals, [[-1, 0, 0], [1, 0, 0], [0, -1, 0], [0, 0, 1],
                                      [-r2, -r2, 0], [0, r2, -r2], [r2, 0, r2],
                                      [-r3, -r3, -r3], [r3, r3, r3]], atol=1e-15)
    assert b.touching(pts).sum(axis=1).tolist() == [1, 1, 1, 1, 2, 2, 2, 3, 3]
    s = b.boundary_sample(0.25)
    assert _on_each_tag_once(s)
    # the lattice's own face assignment is the tag rule's (edges on the first face)
    assert np.all(s.points[s.tags["y0"], 0] > 0) and np.all(s.points[s.tags["y0"], 0] < 2)
    assert np.all(s.points[s.tags["x0"], 0] == 0.0)


@pytest.mark.parametrize("solid", [Ball(0.1, 0.2, 0.3, 0.7), Shell(1, 1, 1, 0.4, 1.0)])
def test_round_solids_normals_analytic_to_1e12(solid):
    s = solid.boundary_sample(0.05)
    assert _on_each_tag_once(s)
    v = s.points - solid.centre
    radial = v / np.linalg.norm(v, axis=1, keepdims=True)
    sign = np.ones(len(v))
    if isinstance(solid, Shell):
        sign[s.tags["inner"]] = -1.0
        assert np.allclose(np.linalg.norm(v[s.tags["inner"]], axis=1), 0.4, atol=1e-12)
    assert np.abs(s.normals - sign[:, None] * radial).max() < 1e-12
    assert np.abs(np.linalg.norm(s.normals, axis=1) - 1).max() < 1e-12
    # outward: a step of 1e-7 along n leaves D, one against n enters it, at every point
    assert np.all(solid.distance(s.points + 1e-7 * s.normals) < 0)
    assert np.all(solid.distance(s.points - 1e-7 * s.normals) > 0)


@pytest.mark.parametrize("solid", [Box(), Cylinder(0, 0, 0.5, 0, 2),
                                   Box() - Ball(0.5, 0.5, 0.5, 0.3),
                                   Ball() | Ball(1, 0, 0, 1), Box() - Box(0.5, 0.5, 0.5, 2, 2, 2)])
def test_tags_partition_and_normals_point_out_everywhere(solid):
    s = solid.boundary_sample(0.1)
    assert _on_each_tag_once(s)
    assert set(s.tags) == set(solid.tags())
    assert np.abs(np.linalg.norm(s.normals, axis=1) - 1).max() < 1e-12
    # at edges and creases too: the bisector points out of D
    assert np.all(solid.distance(s.points + 1e-7 * s.normals) < 0)
    info = solid.boundary_info(s.points)
    for k, name in enumerate(solid.boundary_tags()):
        assert np.array_equal(np.flatnonzero(info.tags == k), s.tags[name])


def test_difference_hole_and_crease_tags():
    d = Box() - Box(0.5, 0.5, 0.5, 2, 2, 2)  # an L-shaped notch: re-entrant edges
    names = np.array((*d.boundary_tags(), "-"))
    info = d.boundary_info([[0.75, 0.5, 0.75], [0.5, 0.5, 0.75], [1.0, 0.25, 0.25]])
    assert names[info.tags].tolist() == ["hole.y0", "hole.x0", "x1"]
    assert names[info.corner_tags].tolist() == ["-", "hole.y0", "-"]
    # the re-entrant edge's bisector points out of D, into the removed box
    assert np.allclose(info.normals[1], [1 / np.sqrt(2), 1 / np.sqrt(2), 0])


def test_particles_carry_tags_and_normals():
    p = generate(Box(), 1000, "grid").with_tags()
    assert p.tag_names == ("x0", "x1", "y0", "y1", "z0", "z1")
    b = p.boundary
    assert np.all(p.tags[b] >= 0) and np.all(p.tags[~b] == -1)
    assert np.abs(np.linalg.norm(p.normals[b], axis=1) - 1).max() < 1e-12
    x1 = p.tag_mask("x1")
    # an x face owns its edges and corners (11 × 11), a y face its edges with z (9 × 11),
    # a z face its inside (9 × 9)
    assert np.allclose(p.points[x1, 0], 1.0) and x1.sum() == 121
    assert p.tag_mask("y0").sum() == 99 and p.tag_mask("z1").sum() == 81


def test_mesh_tags_and_normals_at_faces_edges_vertices(tmp_path):
    import meshio

    v, f = box_mesh(2)
    bottom = np.all(np.isclose(v[f][:, :, 2], 0.0), axis=1)
    phys = np.where(bottom, 1, 2)
    msh = meshio.Mesh(v, [("triangle", f)],
                      cell_data={"gmsh:physical": [phys], "gmsh:geometrical": [phys]},
                      field_data={"bottom": np.array([1, 2]), "walls": np.array([2, 2])})
    path = tmp_path / "box.msh"
    meshio.write(path, msh, file_format="gmsh22", binary=False)
    g = read_surface(str(path))
    names = np.array((*g.boundary_tags(), "-"))
    assert g.boundary_tags() == ("walls", "bottom")  # the order of first appearance
    pts = [[0.3, 0.6, 0.0], [0.0, 0.3, 0.6], [0.3, 0.0, 0.0], [0.0, 0.0, 0.3],
           [0.0, 0.0, 0.0], [0.0, 0.0, 1.0]]
    info = g.boundary_info(pts)
    assert names[info.tags].tolist() == ["bottom", "walls", "walls", "walls", "walls",
                                         "walls"]
    assert names[info.corner_tags].tolist() == ["-", "-", "bottom", "-", "bottom", "-"]
    r2 = 1 / np.sqrt(2)
    assert np.allclose(info.normals[:4], [[0, 0, -1], [-1, 0, 0], [0, -r2, -r2],
                                          [-r2, -r2, 0]], atol=1e-15)
    # a vertex: the area-weighted mean of its triangles' normals, outward
    assert np.abs(np.linalg.norm(info.normals, axis=1) - 1).max() < 1e-12
    assert np.all(info.normals[4] < 0) and info.normals[5][2] > 0
    s = g.boundary_sample(0.1)
    assert _on_each_tag_once(s)
    assert np.allclose(s.points[s.tags["bottom"], 2], 0.0)
    assert np.all(g.distance(s.points + 1e-7 * s.normals) < 0)


# ---------------------------------------------------------------------------- specs, bad input


def test_solid_specs():
    from sphpetsc.geometry.solids_specs import is_solid_spec, solid_from_spec

    assert solid_from_spec("box:0,0,0,2,1,1") == Box(0, 0, 0, 2, 1, 1)
    assert solid_from_spec("ball:0,0,0,0.5") == Ball(0, 0, 0, 0.5)
    assert solid_from_spec("shell:1,1,1,0.2,0.9") == Shell(1, 1, 1, 0.2, 0.9)
    assert solid_from_spec("cylinder:0,0,1,0,3").volume == pytest.approx(3 * np.pi, 1e-15)
    assert is_solid_spec("mesh:a.stl") and not is_solid_spec("disk:0,0,1")
    for spec, msg in [("box:0,0,0,1,1", "box needs 6 values x0,y0,z0,x1,y1,z1, got 5"),
                      ("ball:0,0,0", "ball needs 4 values"),
                      ("shell:0,0,0,1,0.5", "0 < r0 < r1"),
                      ("box:0,0,0,1,0,1", "zero volume"),
                      ("box:0,0,0,1,x,1", "y1 = 'x' is not a number"),
                      ("ball:0,0,0,inf", "finite"),
                      ("cube:0,0,0,1", "unknown 3D domain 'cube'"),
                      ("box", "KIND:VALUES"),
                      ("mesh:", "needs a file name"),
                      ("mesh:/nonexistent/part.stl", "cannot read surface")]:
        with pytest.raises(ValueError, match=msg.replace("(", r"\(")) as err:
            solid_from_spec(spec)
        assert "\n" not in str(err.value)


def test_mesh_spec_open_self_intersecting_and_inward(tmp_path):
    import meshio

    from sphpetsc.geometry.solids_specs import solid_from_spec

    v, f = box_mesh(2)
    cases = {"open.stl": (v, f[1:]), "inward.stl": (v, f[:, ::-1])}
    v2, f2 = box_mesh(2, (0.3, 0.35, 0.4), (1.3, 1.35, 1.4))
    cases["crossing.stl"] = (np.vstack([v, v2]), np.vstack([f, f2 + len(v)]))
    for name, (vv, ff) in cases.items():
        meshio.write(tmp_path / name, meshio.Mesh(vv, [("triangle", ff)]))
    with pytest.raises(ValueError, match="open"):
        solid_from_spec(f"mesh:{tmp_path / 'open.stl'}")
    with pytest.raises(ValueError, match="intersects itself"):
        solid_from_spec(f"mesh:{tmp_path / 'crossing.stl'}")
    with pytest.warns(UserWarning, match="faced inward; flipped"):
        m = solid_from_spec(f"mesh:{tmp_path / 'inward.stl'}")
    assert m.repaired and abs(m.volume - 1.0) < 1e-12
    info = m.boundary_info([[0.5, 0.5, 1.0]])
    assert np.allclose(info.normals, [[0, 0, 1]])


def test_particles_from_arrays_3d_checks():
    from sphpetsc.particles.arrays import from_arrays

    rng = np.random.default_rng(1)
    inner = 0.05 + 0.9 * rng.random((500, 3))
    p = from_arrays(Ball(0.5, 0.5, 0.5, 0.5), inner[np.linalg.norm(inner - 0.5, axis=1)
                                                    < 0.49])
    assert p.tag_names == ("boundary",) and np.all(p.tags[p.boundary] == 0)
    nb = p.normals[p.boundary]
    assert np.allclose(nb, (p.points[p.boundary] - 0.5) / 0.5, atol=1e-12)
    with pytest.raises(ValueError, match=r"3 interior particle\(s\) lie outside"):
        from_arrays(Box(), np.vstack([inner, [[1.5, 0.5, 0.5], [1, 0.5, 0.5],
                                                [0.5, -1, 0.5]]]))
    with pytest.raises(ValueError, match=r"1 boundary particle\(s\) are not on ∂D"):
        from_arrays(Box(), inner, [[0, 0.5, 0.5], [0.01, 0.5, 0.5]])
    with pytest.raises(ValueError, match=r"must be an array of shape \(n, 3\)"):
        from_arrays(Box(), inner[:, :2])
