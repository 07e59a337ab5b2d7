"""Particles (sphpetsc.particles): layouts, split independence, user arrays."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from sphpetsc import (
    Annulus,
    Disk,
    LShape,
    Polygon,
    Rectangle,
    UnitSquare,
    from_arrays,
    generate,
    get_problem,
    get_scheme,
    solve_serial,
)
from sphpetsc.particles.layouts import block_range, boundary_share, grid_shape

DOM = UnitSquare()










# ------------------------------------------------------------------------- particles


@pytest.mark.parametrize("layout", ["grid", "jitter", "halton"])
def test_generate_deterministic(layout):
    a = generate(DOM, 500, layout, seed=4)
    b = generate(DOM, 500, layout, seed=4)
    assert np.array_equal(a.points, b.points)
    assert np.array_equal(a.ids, b.ids)
    assert np.array_equal(a.boundary, b.boundary)
    assert a.spacing == b.spacing


@pytest.mark.parametrize("layout", ["jitter", "halton"])
def test_generate_depends_on_seed(layout):
    a = generate(DOM, 500, layout, seed=4)
    b = generate(DOM, 500, layout, seed=5)
    assert a.points.shape == b.points.shape
    ia, ib = a.points[~a.boundary], b.points[~b.boundary]
    assert np.mean(np.any(ia != ib, axis=1)) > 0.9
    # the boundary particles do not depend on the seed
    assert np.array_equal(a.points[a.boundary], b.points[b.boundary])


def test_grid_does_not_depend_on_seed():
    a = generate(DOM, 500, "grid", seed=4)
    b = generate(DOM, 500, "grid", seed=5)
    assert np.array_equal(a.points, b.points)


@pytest.mark.parametrize("layout", ["grid", "jitter", "halton"])
@pytest.mark.parametrize("size", [2, 3, 7])
def test_generate_split_independent(layout, size):
    whole = generate(DOM, 1000, layout, seed=9)
    parts = [generate(DOM, 1000, layout, seed=9, part=(r, size)) for r in range(size)]
    ids = np.concatenate([q.ids for q in parts])
    assert len(ids) == len(whole)
    assert len(np.unique(ids)) == len(ids)
    pts = np.vstack([q.points for q in parts])
    bnd = np.concatenate([q.boundary for q in parts])
    order = np.argsort(ids)
    worder = np.argsort(whole.ids)
    assert np.array_equal(ids[order], whole.ids[worder])
    assert np.array_equal(pts[order], whole.points[worder])
    assert np.array_equal(bnd[order], whole.boundary[worder])
    for q in parts:
        assert q.n_interior == whole.n_interior
        assert q.n_boundary == whole.n_boundary
        assert q.spacing == whole.spacing


def test_jitter_split_across_random_blocks():
    # more than one block of jitter random numbers (2^16 ids), split mid-block
    n = 70_000
    whole = generate(DOM, n, "jitter", seed=1)
    parts = [generate(DOM, n, "jitter", seed=1, part=(r, 3)) for r in range(3)]
    pts = np.vstack([q.points for q in parts])
    ids = np.concatenate([q.ids for q in parts])
    order = np.argsort(ids)
    assert np.array_equal(pts[order], whole.points[np.argsort(whole.ids)])
    # the second block of offsets is not a copy of the first
    grid = generate(DOM, n, "grid")
    off = whole.points[~whole.boundary] - grid.points[~grid.boundary]
    blk = 1 << 16
    assert not np.allclose(off[:1000], off[blk:blk + 1000])


@pytest.mark.parametrize("layout", ["grid", "jitter", "halton"])
@pytest.mark.parametrize("dom", [UnitSquare(), Rectangle(-1.0, 0.5, 2.0, 1.5)],
                         ids=["square", "rect"])
def test_generate_geometry(layout, dom):
    p = generate(dom, 777, layout, seed=3)
    inner = p.points[~p.boundary]
    bnd = p.points[p.boundary]
    assert np.all(dom.distance(inner) > 0)
    assert np.all(np.abs(dom.distance(bnd)) <= 1e-12)
    assert len(inner) == p.n_interior
    assert len(bnd) == p.n_boundary
    # ids: interior 0..N-1, boundary N..N+Nb-1
    assert np.array_equal(p.ids[~p.boundary], np.arange(p.n_interior))
    assert np.array_equal(p.ids[p.boundary], p.n_interior + np.arange(p.n_boundary))
    # all four corners are boundary particles
    x0, y0, x1, y1 = dom.bounds
    for c in ((x0, y0), (x1, y0), (x1, y1), (x0, y1)):
        assert np.min(np.hypot(*(bnd - c).T)) < 1e-12
    # no duplicates
    assert len(cKDTree(p.points).query_pairs(1e-9)) == 0
    if layout == "halton":
        assert p.n_interior == 777
        assert p.spacing == pytest.approx(np.sqrt(dom.area / 777), rel=1e-14)
    else:
        from sphpetsc.particles.layouts import grid_shape

        nx, ny = grid_shape(dom, 777)
        assert p.n_interior == nx * ny
        assert abs(nx * ny - 777) <= max(nx, ny)


def test_grid_counts():
    p = generate(DOM, 1600, "grid")
    assert p.n_interior == 1600
    assert p.n_boundary == 4 * 41
    xs = np.unique(p.points[~p.boundary, 0])
    assert len(xs) == 40
    assert np.allclose(np.diff(xs), 1 / 41)
    assert p.spacing == pytest.approx(1 / 41)
    p = generate(DOM, 1000, "grid")
    assert p.n_interior == 32 * 31
    p = generate(Rectangle(0, 0, 4, 1), 400, "grid")
    assert p.n_interior == 40 * 10


def test_jitter_is_bounded_by_a_quarter_step():
    g = generate(DOM, 900, "grid")
    j = generate(DOM, 900, "jitter", seed=2)
    off = (j.points[~j.boundary] - g.points[~g.boundary]) / g.spacing
    assert np.all(np.abs(off) <= 0.25 + 1e-12)
    assert np.max(np.abs(off)) > 0.2
    assert np.array_equal(j.points[j.boundary], g.points[g.boundary])


def test_from_arrays_user_points():
    rng = np.random.default_rng(0)
    inner = 0.05 + 0.9 * rng.random((50, 2))
    p = from_arrays(DOM, inner)
    assert p.layout == "user"
    assert p.n_interior == 50
    assert np.array_equal(p.points[~p.boundary], inner)
    assert np.array_equal(p.ids[~p.boundary], np.arange(50))
    bnd = p.points[p.boundary]
    assert np.all(np.abs(DOM.distance(bnd)) <= 1e-12)
    assert p.spacing == pytest.approx(np.sqrt(1 / 50))
    assert p.n_boundary == len(bnd) > 0
    # explicit boundary and spacing
    b = DOM.boundary_points(0.1)
    p2 = from_arrays(DOM, inner, boundary=b, spacing=0.2)
    assert np.array_equal(p2.points[p2.boundary], b)
    assert p2.spacing == 0.2
    assert np.array_equal(p2.ids, np.arange(50 + len(b)))
    # a share of a distributed set
    p3 = from_arrays(DOM, inner[:10], boundary=b[:4], spacing=0.2, id_offset=(20, 3),
                     totals=(50, len(b)))
    assert np.array_equal(p3.ids[:10], 20 + np.arange(10))
    assert np.array_equal(p3.ids[10:], 50 + 3 + np.arange(4))
    # and it solves u1 exactly with user particles
    sol = solve_serial(p2, get_problem("u1"), get_scheme("lsq"))
    assert sol.delta < 1e-10





@pytest.mark.parametrize("dom", [Rectangle(0.0, 0.0, 2.0, 0.5), Disk(0.1, 0.2, 0.7),
                                 Annulus(0.0, 0.0, 0.3, 1.0), LShape(),
                                 Polygon([(0, 0), (3, 0), (3, 2), (0, 2)],
                                         [[(0.5, 0.5), (1, 0.5), (1, 1)]])])
@pytest.mark.parametrize("layout", ["grid", "halton"])
def test_each_rank_makes_only_its_share_of_the_boundary(dom, layout, monkeypatch):
    whole = generate(dom, 800, layout, seed=2)
    bnd = whole.points[whole.boundary]
    if isinstance(dom, Rectangle) and layout == "grid":  # its boundary follows the lattice
        nx, ny = grid_shape(dom, 800)
        nb = 2 * (nx + ny + 2)
        blocks = [(dom.boundary_points_counts(nx + 1, ny + 1, *block_range(nb, (r, 3))), nb,
                   block_range(nb, (r, 3))[0]) for r in range(3)]
    else:
        blocks = [boundary_share(dom, whole.spacing, (r, 3)) for r in range(3)]
    assert [b[1] for b in blocks] == [len(bnd)] * 3
    assert [b[2] for b in blocks] == [r * len(bnd) // 3 for r in range(3)]
    assert np.array_equal(np.vstack([b[0] for b in blocks]), bnd)
    # a rank's generate never builds the whole boundary (only its block)
    def whole_boundary(self, spacing):
        raise AssertionError("a rank built every boundary particle, not just its share")
    monkeypatch.setattr(type(dom), "boundary_points", whole_boundary)
    q = generate(dom, 800, layout, seed=2, part=(1, 3))
    assert np.array_equal(q.points[q.boundary], blocks[1][0])


def test_boundary_share_of_a_domain_without_blocks_slices_the_whole():
    class Plain:  # a user's Domain with only the protocol's methods
        def __init__(self):
            self._d = Disk(0.0, 0.0, 1.0)
        bounds = property(lambda self: self._d.bounds)
        area = property(lambda self: self._d.area)
        perimeter = property(lambda self: self._d.perimeter)
        def distance(self, p):
            return self._d.distance(p)
        def project(self, p):
            return self._d.project(p)
        def boundary_points(self, spacing):
            return self._d.boundary_points(spacing)
    blk, total, first = boundary_share(Plain(), 0.05, (2, 3))
    whole = Disk(0.0, 0.0, 1.0).boundary_points(0.05)
    assert total == len(whole) and np.array_equal(blk, whole[first:])
