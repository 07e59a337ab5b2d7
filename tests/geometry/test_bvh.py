"""The one BVH of the nearest searches (sphpetsc.geometry.bvh): in 2D and 3D each node's box
holds its primitives' boxes, the children split the parent's range at its middle, leaves
hold at most ``leaf``; and the 2D and 3D searches built on it find the brute-force
nearest primitive."""

import numpy as np
import pytest

from sphpetsc.geometry.bvh import build_bvh


@pytest.mark.parametrize("d", [2, 3])
def test_tree_bounds_its_primitives_and_halves_ranges(d):
    rng = np.random.default_rng(d)
    c = rng.random((1000, d))
    half = 0.01 * rng.random((1000, d))
    lo, hi = c - half, c + half
    perm, blo, bhi, left, right, start, end = build_bvh(lo, hi, c, 4)
    assert np.array_equal(np.sort(perm), np.arange(1000))
    for k in range(len(start)):
        idx = perm[start[k]:end[k]]
        assert np.all(blo[k] == lo[idx].min(axis=0)) and np.all(bhi[k] == hi[idx].max(axis=0))
        if left[k] < 0:
            assert end[k] - start[k] <= 4
        else:
            s, e = start[k], end[k]
            assert (start[left[k]], end[left[k]], start[right[k]], end[right[k]]) == (
                s, s + (e - s) // 2, s + (e - s) // 2, e)
            assert left[k] > k and right[k] > k  # breadth first


def test_searches_find_the_nearest_segment_and_triangle():
    from sphpetsc.geometry.polygon import Polygon
    from sphpetsc.geometry.surface import SurfaceMesh, torus

    t = np.linspace(0, 2 * np.pi, 300, endpoint=False)
    r = 1 + 0.3 * np.sin(5 * t)
    poly = Polygon(np.column_stack([r * np.cos(t), r * np.sin(t)]))
    q = np.random.default_rng(0).uniform(-1.5, 1.5, (500, 2))
    a = poly.loops[0]
    b = np.roll(a, -1, axis=0)
    e = b - a
    s = np.clip(((q[:, None] - a[None]) * e[None]).sum(2) / (e * e).sum(1), 0, 1)
    brute = np.linalg.norm(q[:, None] - (a[None] + s[..., None] * e[None]), axis=2).min(1)
    assert np.allclose(np.abs(poly.distance(q)), brute, rtol=0, atol=1e-13)
    v, f = torus(1.0, 0.35, 40, 16)
    mesh = SurfaceMesh(v, f)
    p = np.random.default_rng(1).uniform(-1.5, 1.5, (300, 3))
    d, x, face, _ = mesh.nearest(p)
    tri = mesh.vertices[mesh.faces]
    # no point of a dense sample of the surface is nearer than the point found, and that
    # point is on its triangle at the distance reported
    w = np.array([(i, j) for i in range(5) for j in range(5 - i)]) / 4.0
    bary = np.column_stack([w, 1.0 - w.sum(axis=1)])
    sample = np.einsum("sk,fkd->fsd", bary, tri).reshape(-1, 3)
    assert np.all(np.linalg.norm(p[:, None] - sample[None], axis=2).min(1) >= d - 1e-12)
    assert np.allclose(np.linalg.norm(p - x, axis=1), d)
    n = np.cross(tri[face, 1] - tri[face, 0], tri[face, 2] - tri[face, 0])
    assert np.allclose(((x - tri[face, 0]) * n).sum(1), 0.0, atol=1e-12)
