"""Domains beyond the square (issue 10): queries, validation, particles, exactness, orders."""

from __future__ import annotations

import numpy as np
import pytest
import shapely
from conftest import run_mpi_json

import sphpetsc
from sphpetsc.geometry.polygon import LShape, Polygon, signed_area
from sphpetsc.geometry.protocol import Domain
from sphpetsc.geometry.shapes import Annulus, Disk, Rectangle, UnitSquare
from sphpetsc.geometry.specs import domain_from_spec
from sphpetsc.particles.arrays import from_arrays
from sphpetsc.particles.layouts import generate
from sphpetsc.problems.expressions import problem_from_strings
from sphpetsc.problems.problem import get_problem

#: A non-convex polygon (an L) with two holes, a square and a triangle.
PLATE = Polygon([(0, 0), (2, 0), (2, 0.8), (1, 0.8), (1, 1.6), (0, 1.6)],
                [[(0.2, 0.2), (0.5, 0.2), (0.5, 0.5), (0.2, 0.5)],
                 [(1.3, 0.2), (1.7, 0.2), (1.5, 0.55)]])

DOMAINS = {
    "rectangle": Rectangle(-1.0, 0.0, 1.0, 0.5),
    "disk": Disk(0.2, -0.1, 0.8),
    "annulus": Annulus(0.0, 0.0, 0.3, 1.0),
    "lshape": LShape(),
    "plate": PLATE,
    "box-minus-disk": Rectangle(0, 0, 1, 1).to_polygon() - Disk(0.5, 0.5, 0.2).to_polygon(64),
}

LSQ = sphpetsc.get_scheme("lsq")
#: lsq with a quartic fit. The default cubic lsq (7-point rule) mixes two O(dx²) error terms
#: of opposite sign on Halton particles, so over 2,000–12,000 particles its measured order
#: wanders (1.6–2.3 pairwise on PLATE), and for a harmonic u (the disk's exp(x) sin(y), where
#: the kernel's h² term vanishes) it sits on a ~1e-6 floor, on the square [-1, 1]² too. The
#: quartic fit leaves the kernel's clean O(h²) (or, for harmonic u, better).
LSQ4 = sphpetsc.get_scheme("lsq", degree=4, neighbours=30)


def _shapely(dom) -> shapely.Geometry:
    if isinstance(dom, Polygon):
        return shapely.Polygon(dom.outer, dom.holes)
    if isinstance(dom, Disk):
        return shapely.Point(dom.cx, dom.cy).buffer(dom.r, 4096)
    if isinstance(dom, Annulus):
        c = shapely.Point(dom.cx, dom.cy)
        return c.buffer(dom.r1, 4096).difference(c.buffer(dom.r0, 4096))
    return shapely.box(*dom.bounds)


def _random_points(dom, n, seed=0, pad=0.2):
    x0, y0, x1, y1 = dom.bounds
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(x0 - pad, x1 + pad, n), rng.uniform(y0 - pad, y1 + pad, n)])


# ---------------------------------------------------------------------------- queries


@pytest.mark.parametrize("name", list(DOMAINS))
def test_queries_against_shapely(name):
    dom = DOMAINS[name]
    assert isinstance(dom, Domain)
    ref = _shapely(dom)
    pts = _random_points(dom, 3000)
    d = dom.distance(pts)
    exp = shapely.distance(ref.boundary, shapely.points(pts))
    inside = shapely.contains_xy(ref, pts[:, 0], pts[:, 1])
    tol = 1e-4 if isinstance(dom, (Disk, Annulus)) else 1e-12  # shapely's circles are polygons
    assert np.allclose(np.abs(d), exp, atol=tol)
    far = np.abs(d) > tol
    assert np.array_equal((d > 0)[far], inside[far])
    # the projection is on ∂D and is a nearest point
    q = dom.project(pts)
    assert np.allclose(np.abs(dom.distance(q)), 0.0, atol=1e-12)
    assert np.allclose(np.hypot(*(pts - q).T), np.abs(d), atol=1e-12)
    assert dom.area == pytest.approx(ref.area, rel=1e-6 if tol > 1e-9 else 1e-12)
    assert dom.perimeter == pytest.approx(ref.boundary.length, rel=1e-6 if tol > 1e-9 else 1e-12)


def test_polygon_query_large():
    """A 2,000-edge star with a hole: the tree search equals brute force."""
    t = np.linspace(0, 2 * np.pi, 1800, endpoint=False)
    r = 1 + 0.3 * np.sin(7 * t)
    hole = 0.1 * np.column_stack([np.cos(t[::9]), np.sin(t[::9])])
    dom = Polygon(np.column_stack([r * np.cos(t), r * np.sin(t)]), [hole])
    pts = _random_points(dom, 2000, seed=3)
    a, b = dom._edges
    e = b - a
    tt = np.clip(np.einsum("pke,ke->pk", pts[:, None, :] - a[None], e) / (e * e).sum(1), 0, 1)
    brute = np.hypot(*(pts[:, None, :] - (a + tt[..., None] * e)).transpose(2, 0, 1)).min(1)
    d = dom.distance(pts)
    assert np.allclose(np.abs(d), brute, atol=1e-14)
    assert np.array_equal(d > 0, dom.contains(pts))
    # near the vertices (where the sign comes from the pseudo-normal), inside and outside
    v = np.vstack(dom.loops)
    rng = np.random.default_rng(1)
    near = np.repeat(v, 3, axis=0) + rng.normal(scale=1e-4, size=(3 * len(v), 2))
    dn = dom.distance(near)
    far = np.abs(dn) > 1e-12
    assert np.array_equal((dn > 0)[far], dom.contains(near)[far])


@pytest.mark.parametrize("name", list(DOMAINS))
def test_boundary_points_on_boundary_with_corners(name):
    dom = DOMAINS[name]
    sp = 0.05
    b = dom.boundary_points(sp)
    assert np.abs(dom.distance(b)).max() < 1e-12
    assert len(b) == pytest.approx(dom.perimeter / sp, rel=0.1)
    assert len(np.unique(b.round(12), axis=0)) == len(b)
    for loop in getattr(dom, "loops", ()):  # every corner (turn > 10°) is a particle
        e_in, e_out = loop - np.roll(loop, 1, 0), np.roll(loop, -1, 0) - loop
        turn = np.arctan2(np.cross(e_in, e_out), np.einsum("ij,ij->i", e_in, e_out))
        corners = loop[np.abs(turn) > np.deg2rad(10)]
        assert len(corners) >= 3 or name == "box-minus-disk"
        for v in corners:
            assert np.hypot(*(b - v).T).min() < 1e-12


def test_polygon_orientation_normalised():
    sq = [(0, 0), (1, 0), (1, 1), (0, 1)]
    hole = [(0.4, 0.4), (0.6, 0.4), (0.6, 0.6), (0.4, 0.6)]
    a = Polygon(sq, [hole])
    b = Polygon(sq[::-1], [hole[::-1]])
    for p in (a, b):
        assert signed_area(p.outer) > 0 and signed_area(p.holes[0]) < 0
        assert p.area == pytest.approx(0.96)
    pts = np.array([[0.5, 0.5], [0.2, 0.5], [1.5, 0.5]])
    assert np.allclose(a.distance(pts), [-0.1, 0.2, -0.5])
    assert np.allclose(b.distance(pts), a.distance(pts))


# ---------------------------------------------------------------------------- validation


@pytest.mark.parametrize("outer,holes,msg", [
    ([(0, 0), (1, 1), (1, 0), (0, 1)], [], r"polygon outer loop intersects itself near \(0\.5, "
                                          r"0\.5\)"),
    ([(0, 0), (1, 0)], [], r"polygon outer loop has 2 distinct vertices; a loop needs at least 3"),
    ([(0, 0), (1, 0), (0, 0), (1, 0)], [], r"polygon outer loop has zero area"),
    ([(0, 0), (1, 0), (1, 0), (0, 0)], [], r"has 2 distinct vertices"),
    ([(0, 0), (1, 0), (2, 0)], [], r"polygon outer loop has zero area"),
    ([(0, 0), (1, 0), (1, 1), (0, 1)], [[(2, 2), (3, 2), (3, 3)]],
     r"polygon hole 0 lies outside the outer loop"),
    ([(0, 0), (1, 0), (1, 1), (0, 1)], [[(0.5, 0.5), (1.5, 0.5), (0.5, 0.8)]],
     r"polygon hole 0 crosses the outer loop near"),
    ([(0, 0), (1, 0), (1, 1), (0, 1)], [[(0.2, 0.2), (0.6, 0.2), (0.2, 0.6)],
                                        [(0.3, 0.3), (0.7, 0.3), (0.3, 0.7)]],
     r"polygon holes 0 and 1 overlap"),
    ([(0, 0), (1, 0), (1, 1), (0, 1)], [[(0.2, 0.2), (0.4, 0.4), (0.2, 0.4), (0.4, 0.2)]],
     r"polygon hole 0 intersects itself"),
    ([(0, 0), (1, 0), (1, 1), (0, 1)], [[(0.2, 0.2), (0.4, 0.2)]], r"polygon hole 0 has 2"),
    ([(0, 0), (1, 0), (np.nan, 1)], [], r"polygon outer loop has NaN or infinite"),
    ([0, 1, 2], [], r"polygon outer loop must be an array of \(x, y\) vertices"),
])
def test_bad_polygons(outer, holes, msg):
    with pytest.raises(ValueError, match=msg) as exc:
        Polygon(outer, holes)
    assert "\n" not in str(exc.value)


@pytest.mark.parametrize("cls,args,msg", [
    (Disk, (0, 0, 0), r"disk needs a radius r > 0"),
    (Disk, (0, 0, -1), r"disk needs a radius r > 0"),
    (Disk, (np.nan, 0, 1), r"disk needs finite numbers"),
    (Annulus, (0, 0, 1, 0.5), r"annulus needs radii 0 < r0 < r1"),
    (Annulus, (0, 0, 0, 1), r"annulus needs radii 0 < r0 < r1"),
])
def test_bad_curved(cls, args, msg):
    with pytest.raises(ValueError, match=msg):
        cls(*args)


def test_composition():
    d = Rectangle(0, 0, 2, 1).to_polygon() - Disk(1, 0.5, 0.25).to_polygon(128)
    assert len(d.holes) == 1
    assert d.area == pytest.approx(2 - np.pi * 0.25**2, rel=1e-3)
    u = Rectangle(0, 0, 1, 1).to_polygon() | Rectangle(0.5, 0.5, 1.5, 1.5).to_polygon()
    assert u.area == pytest.approx(1.75)
    with pytest.raises(ValueError, match=r"a domain must be one connected polygon.*2 part"):
        Rectangle(0, 0, 1, 1).to_polygon() | Rectangle(2, 2, 3, 3).to_polygon()


# ---------------------------------------------------------------------------- specs


@pytest.mark.parametrize("spec,cls,area", [
    ("square", Rectangle, 1.0), ("rectangle:0,0,2,1", Rectangle, 2.0),
    ("disk:0,0,1", Disk, np.pi), ("annulus:0,0,0.3,1", Annulus, np.pi * 0.91),
    ("lshape", Polygon, 3.0), (" Disk:1,1,0.5 ", Disk, np.pi / 4),
])
def test_domain_specs(spec, cls, area):
    d = domain_from_spec(spec)
    assert isinstance(d, cls) and d.area == pytest.approx(area)


@pytest.mark.parametrize("spec,why", [
    ("circle:0,0,1", r"unknown kind 'circle'"), ("disk:0,0", r"disk needs 3 comma-separated "
                                                             r"numbers, got 2"),
    ("disk:0,0,a", r"disk needs 3 comma-separated numbers"), ("annulus:1", r"needs 4"),
    ("rectangle:1,0,0,1", r"rectangle needs finite x0 < x1"),
    ("annulus:0,0,1,0.5", r"annulus needs radii"), ("square:1", r"square takes no parameters"),
    ("polygon:", r"polygon needs a file name"), ("", r"empty"),
])
def test_bad_domain_specs(spec, why):
    with pytest.raises(ValueError, match=why) as exc:
        domain_from_spec(spec)
    msg = str(exc.value)
    assert "\n" not in msg and "accepted forms: square, rectangle:x0,y0,x1,y1, " \
        "disk[:cx,cy,r], annulus[:cx,cy,r0,r1], lshape, polygon:FILE, mesh:FILE, " \
        "box:x0,y0,z0,x1,y1,z1, ball:cx,cy,cz,r, shell:cx,cy,cz,r0,r1" in msg


@pytest.mark.parametrize("spec,cls,area", [("disk", Disk, np.pi), ("annulus", Annulus,
                                                                    0.75 * np.pi)])
def test_bare_disk_and_annulus_take_the_defaults(spec, cls, area):
    d = domain_from_spec(spec)
    assert isinstance(d, cls) and d.area == pytest.approx(area)


def test_polygon_spec_missing_file(tmp_path):
    with pytest.raises(ValueError, match=r"nope\.txt: no such file"):
        domain_from_spec(f"polygon:{tmp_path / 'nope.txt'}")


# ---------------------------------------------------------------------------- particles


@pytest.mark.parametrize("name", ["disk", "annulus", "lshape", "plate"])
@pytest.mark.parametrize("layout", ["grid", "jitter", "halton"])
def test_generate_exact_count_split_independent(name, layout):
    dom = DOMAINS[name]
    n = 700
    whole = generate(dom, n, layout, seed=4)
    assert whole.n_interior == n and np.count_nonzero(~whole.boundary) == n
    assert whole.domain is dom
    assert dom.distance(whole.interior).min() > 0
    assert np.abs(dom.distance(whole.points[whole.boundary])).max() < 1e-12
    assert np.array_equal(np.sort(whole.ids), np.arange(n + whole.n_boundary))
    parts = [generate(dom, n, layout, seed=4, part=(r, 3)) for r in range(3)]
    ids = np.concatenate([p.ids for p in parts])
    pts = np.vstack([p.points for p in parts])
    o = np.argsort(ids)
    assert np.array_equal(ids[o], np.sort(whole.ids))
    assert np.array_equal(pts[o], whole.points[np.argsort(whole.ids)])
    # boundary spacing about the interior spacing
    assert whole.n_boundary == pytest.approx(dom.perimeter / whole.spacing, rel=0.15)


def test_unit_square_layouts_unchanged():
    """The numbers in the docs depend on these: first points and ids of each layout."""
    g = generate(UnitSquare(), 100, "grid")
    assert g.n_interior == 100 and g.points[0].tolist() == pytest.approx([1 / 11, 1 / 11])
    h = generate(UnitSquare(), 1000, "halton", seed=0)
    from scipy.stats import qmc

    try:
        eng = qmc.Halton(d=2, scramble=True, rng=np.random.default_rng(0))
    except TypeError:  # scipy < 1.15
        eng = qmc.Halton(d=2, scramble=True, seed=np.random.default_rng(0))
    ref = eng.random(1000)
    assert np.array_equal(h.interior, ref)
    assert h.n_boundary == 4 * round(1 / h.spacing)


# ---------------------------------------------------------------------------- from_arrays


def test_from_arrays_empty_share_with_totals():
    p = from_arrays(DOMAINS["disk"], np.zeros((0, 2)), np.zeros((0, 2)), spacing=0.1,
                    id_offset=(5, 3), totals=(10, 6))
    assert len(p) == 0 and p.n_interior == 10 and p.n_boundary == 6


@pytest.mark.mpi
def test_from_arrays_comm_two_ranks():
    """Rank 0 passes every array, rank 1 empty ones: ids and totals agree with a whole set;
    bad data on one rank makes every rank raise (no hang)."""
    r0, r1 = run_mpi_json(2, "from_arrays_two_ranks", timeout=120)
    for r in (r0, r1):
        assert r["same_comm_and_domain"] and r["ids_once"], r
        assert r["n_interior"] == 300 and r["n_boundary"] == r["ref_boundary"], r
        assert r["own_boundary"] > 0, r  # each rank its block of the placed boundary
    assert r0["raised"] == "RankError" and "rank 1" in r0["message"], r0
    assert r1["raised"] == "ValueError" and "outside the domain" in r1["message"], r1


# ---------------------------------------------------------------------------- solutions


@pytest.mark.parametrize("name", list(DOMAINS))
def test_linear_exact_on_every_domain(name):
    dom = DOMAINS[name]
    p = generate(dom, 600, "halton", seed=1)
    sol = sphpetsc.solve_serial(p, get_problem("u1"), LSQ)
    assert sol.delta < 1e-10


def _order(dom, problem, scheme=LSQ, counts=(2000, 5000, 12000), seed=0):
    """Least-squares order in dx ∝ N^{-1/2} of δ over Halton particles (one process)."""
    deltas = []
    for n in counts:
        sol = sphpetsc.solve(generate(dom, n, "halton", seed=seed), problem, scheme)
        deltas.append(sol.delta)
    slope = np.polyfit(np.log(counts), np.log(deltas), 1)[0]
    return -2.0 * slope, deltas


def test_order_disk():
    order, d = _order(Disk(0, 0, 1), problem_from_strings(exact="exp(x)*sin(y)"), LSQ4)
    assert order >= 1.8, (order, d)
    assert d[-1] < 1e-8


def test_order_annulus():
    order, d = _order(Annulus(0, 0, 0.3, 1),
                      problem_from_strings(exact="log(sqrt(x**2 + y**2)) + x*y**2"))
    assert order >= 1.8, (order, d)
    assert d[-1] < 1e-4


def test_order_polygon_with_two_holes():
    order, d = _order(PLATE, problem_from_strings(exact="sin(3*x)*cos(2*y) + x**2"), LSQ4)
    assert order >= 1.8, (order, d)
    assert d[-1] < 1e-4


@pytest.mark.parametrize("name, dom, exact, order_min, last_max", [
    # measured (Halton 2,000 / 5,000 / 12,000, seed 0): orders 5.72, 5.21 and 3.80;
    # δ at 12,000 6.8e-11, 2.7e-6 and 2.0e-8
    ("disk", Disk(0, 0, 1), "exp(x)*sin(y)", 3.5, 1e-9),
    ("annulus", Annulus(0, 0, 0.3, 1), "log(sqrt(x**2 + y**2)) + x*y**2", 3.5, 1e-5),
    ("plate", PLATE, "sin(3*x)*cos(2*y) + x**2", 3.5, 1e-7),
])
def test_order_of_the_default_scheme(name, dom, exact, order_min, last_max):
    """The default scheme (lsq4p, fourth order) on the curved and holed domains."""
    order, d = _order(dom, problem_from_strings(exact=exact), sphpetsc.get_scheme())
    assert order >= order_min, (name, order, d)
    assert d[-1] < last_max, (name, d)


@pytest.mark.mpi
def test_mpi_agrees_on_polygon_with_holes():
    """1, 2 and 3 ranks give the same solution to 1e-10 on the plate with two holes."""
    import tempfile
    from pathlib import Path

    with tempfile.TemporaryDirectory() as tmp:
        for n in (1, 2, 3):
            owned = run_mpi_json(n, "polygon_ranks", timeout=180, cwd=tmp)
            assert len(owned) == n and min(owned) > 0, owned  # every rank solved a share
        u = [np.load(Path(tmp) / f"u{n}.npy") for n in (1, 2, 3)]
    assert np.abs(u[1] - u[0]).max() < 1e-10 and np.abs(u[2] - u[0]).max() < 1e-10
