"""The partition's Morton keys, key boxes and halo in 2 and 3 dimensions (points (n, d))."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import run_mpi_json

from sphpetsc.parallel.partition import _box_distance, key_range_boxes, morton_keys


def test_keys_interleave_the_axes():
    cell2 = 1.0 / (1 << 21)
    p = np.array([[0, 0], [1, 0], [0, 1], [1, 1], [2, 0]]) * cell2 + cell2 / 2
    assert morton_keys(p, (0, 0, 1, 1)).tolist() == [0, 1, 2, 3, 4]
    cell3 = 1.0 / (1 << 17)
    q = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1], [2, 0, 0]]
                 ) * cell3 + cell3 / 2
    assert morton_keys(q, (0, 0, 0, 1, 1, 1)).tolist() == [0, 1, 2, 4, 7, 8]
    top = morton_keys(np.array([[1.0, 1.0, 1.0]]), (0, 0, 0, 1, 1, 1))[0]
    assert top == 2**51 - 1  # 17 bits per axis: exact in the float64 rows packed


@pytest.mark.parametrize("d", [2, 3])
def test_key_range_boxes_cover_exactly_the_range(d):
    rng = np.random.default_rng(d)
    pts = rng.uniform(-1, 2, size=(5000, d))
    bounds = (*([-1.0] * d), *([2.0] * d))
    keys = morton_keys(pts, bounds)
    ks = np.sort(keys)
    for a, b in ((ks[10], ks[3000]), (ks[0], ks[-1]), (ks[77], ks[78])):
        boxes = key_range_boxes(a, b, bounds, d)
        assert boxes.shape[1] == 2 * d
        inside = (keys >= a) & (keys <= b)
        dist = _box_distance(pts, boxes)
        assert np.all(dist[inside] == 0) and np.all(dist[~inside] > 0)


def test_bad_dimension_and_bounds():
    with pytest.raises(ValueError, match="Morton keys need points in 2 or 3 dimensions"):
        morton_keys(np.zeros((3, 4)), (0,) * 8)
    with pytest.raises(ValueError, match="bounds of 3-dimensional points must be 6 numbers"):
        morton_keys(np.zeros((3, 3)), (0, 0, 1, 1))


@pytest.mark.mpi
def test_partition_and_halo_in_3d():
    for r in run_mpi_json(2, "partition_halo_3d", timeout=180):
        assert r["dim"] == 3 and r["keys_sorted"] and r["all_ids_once"], r
        assert r["own_points_kept"], r
        assert r["needed"] > 0 and r["missing"] == 0, r  # the whole radius is held


def test_3d_particles_are_tagged_from_their_solid():
    """A solid that only has its own boundary sample (geometry.solids) tags its own
    boundary particles by looking them up in it; given points it cannot tag."""
    from sphpetsc.geometry.protocol import boundary_info, boundary_tags
    from sphpetsc.geometry.solids import Box
    from sphpetsc.particles.layouts3d import generate as generate3

    box = Box()
    p = generate3(box, 500, "grid").with_tags()
    assert p.tag_names == boundary_tags(box) == ("x0", "x1", "y0", "y1", "z0", "z1")
    b = p.points[p.boundary]
    on_x0 = p.boundary_tag_ids == 0
    assert on_x0.any() and np.all(b[on_x0, 0] == 0)
    # the face's own particles carry its normal; its edges the bisector of two faces
    face = on_x0 & (b[:, 1] > 0) & (b[:, 1] < 1) & (b[:, 2] > 0) & (b[:, 2] < 1)
    assert face.any() and np.all(p.boundary_normals[face] == [-1, 0, 0])
    edge = on_x0 & ~face
    assert np.allclose(np.linalg.norm(p.boundary_normals[edge], axis=1), 1.0)
    assert np.all(p.boundary_normals[edge][:, 0] < 0)
    # a solid tags any points given to it, as the partition's tags say
    assert (boundary_info(box, b[:3]).tags.tolist()
            == box.boundary_info(b[:3]).tags.tolist())
