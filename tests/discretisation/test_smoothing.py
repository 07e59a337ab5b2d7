"""The local smoothing length (sphpetsc/smoothing.py) and graded particles."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import run_mpi_json
from scipy.spatial import cKDTree

from sphpetsc import UnitSquare, assemble_rows, generate, get_problem, get_scheme, solve_serial
from sphpetsc.discretisation.smoothing import local_spacing, row_smoothing_lengths
from sphpetsc.geometry.polygon import LShape

DOM = UnitSquare()


def corner_density(beta: float):
    """Particle density ∝ (0.1/(r + 0.1))^β, r the distance to the corner (0, 0)."""
    return lambda p: (0.1 / (np.hypot(p[:, 0], p[:, 1]) + 0.1)) ** beta


def test_local_spacing_on_a_grid_is_the_lattice_step():
    p = generate(DOM, 40 * 40, "grid")
    s, reach = local_spacing(p.points, p.ids, DOM)
    dx = 1.0 / 41
    inner = DOM.distance(p.points) > 10 * dx  # beyond the averaging's reach of ∂D
    # the 16th neighbour is at √5 dx: sqrt(5π/16) = 0.991
    assert np.allclose(s[inner], np.sqrt(5 * np.pi / 16) * dx, rtol=1e-12)
    # next to ∂D the disk is cut by the edge, and the estimate holds (corners aside)
    edge = (DOM.distance(p.points) < 3 * dx) & (np.minimum.reduce(
        [p.points[:, 0], 1 - p.points[:, 0]]) > 4 * dx)
    assert np.all(np.abs(s[edge] / dx - 1.0) < 0.12), (s[edge] / dx).min()
    assert np.all(reach >= np.sqrt(5) * dx * (1 - 1e-12))


def test_local_h_on_uniform_particles_is_nearly_the_global_one():
    p = generate(DOM, 3000, "halton", seed=1)
    rows = np.flatnonzero(~p.boundary)
    hl, _ = row_smoothing_lengths(p.points, p.ids, rows, DOM, "local", "shrink",
                                  2 * p.spacing, 2.0, 1.0)
    hg, _ = row_smoothing_lengths(p.points, p.ids, rows, DOM, "global", "shrink",
                                  2 * p.spacing, 2.0, 1.0)
    far = DOM.distance(p.points[rows]) > 3 * p.spacing
    ratio = hl[far] / hg[far]
    assert abs(np.median(ratio) - 1.0) < 0.05 and ratio.min() > 0.8 and ratio.max() < 1.2
    prob = get_problem("u3")
    dg = solve_serial(p, prob, get_scheme("lsq")).delta
    dl = solve_serial(p, prob, get_scheme("lsq", smoothing="local")).delta
    assert 0.7 < dl / dg < 1.4, (dl, dg)


def _graded_deltas(scheme: str, beta: float, counts, kappa: float = 2.0) -> dict:
    """δ of u3 with the global and the local h on the same graded particles, per N."""
    prob = get_problem("u3")
    out = {}
    for n in counts:
        p = generate(DOM, n, "halton", seed=0, density=corner_density(beta))
        out[n] = [solve_serial(p, prob, get_scheme(scheme, smoothing=sm, kappa=kappa)).delta
                  for sm in ("global", "local")]
    return out


def _order(res: dict, col: int) -> float:
    (n0, a), (n1, b) = sorted(res.items())
    return 2 * np.log(a[col] / b[col]) / np.log(n1 / n0)


def test_graded_particles_local_beats_global_and_keeps_the_order():
    """lsq, strong grading (β = 2): order 2 kept, and 8x below the global h (measured
    global 5.19e-2 / 1.35e-2, local 6.36e-3 / 1.70e-3, local order 1.91; 1.74 on the
    particles of the graded-gap patch, /tmp/patches/G-graded-gap.patch: an order over one
    factor 4 in N moves by ±0.15 with the Halton set; docs/results/graded/graded.md has
    4,000 … 64,000,
    orders 2.07 / 1.76 and 2.09 / 1.95)."""
    res = _graded_deltas("lsq", 2.0, (2000, 8000))
    for n, (dg, dl) in res.items():
        assert dl < dg / 4, (n, dg, dl)
    assert _order(res, 1) > 1.7, res
    # milder grading (β = 1): measured global 7.80e-3, local 3.73e-3
    (dg, dl), = _graded_deltas("lsq", 1.0, (2000,)).values()
    assert dl < dg / 1.6, (dg, dl)


def test_graded_particles_fourth_order_local_h():
    """lsq4p with κ = 1.5, β = 1: order ≥ 3.6 and below the global h (measured global
    4.76e-4 / 3.33e-5, local 2.03e-4 / 7.81e-6, order 4.7; with the graded-gap patch
    4.65e-4 / 3.21e-5 and 2.71e-4 / 7.25e-6). At the preset's κ = 2 the global rule is
    the better one on these particles (docs/results/graded/graded.md, the κ scan, says why)."""
    res = _graded_deltas("lsq4p", 1.0, (1000, 4000), kappa=1.5)
    for n, (dg, dl) in res.items():
        assert dl < dg / 1.5, (n, dg, dl)
    assert _order(res, 1) > 3.6, res


def test_local_rows_from_a_subset_within_reach_equal_full():
    p = generate(DOM, 1500, "halton", seed=2, density=corner_density(2.0))
    sch = get_scheme("lsq", smoothing="local")
    prob = get_problem("u3")
    inner = np.flatnonzero(~p.boundary)
    rows = inner[np.argsort(np.hypot(*(p.points[inner] - 0.3).T))[:25]]
    full = assemble_rows(p.points, p.boundary, p.ids, rows, DOM, prob, sch, p.spacing)
    tree = cKDTree(p.points)
    keep = sorted(set().union(*(tree.query_ball_point(p.points[r], rad * (1 + 1e-12))
                                for r, rad in zip(rows, full.reach))))
    assert len(keep) < 0.7 * len(p)
    sub_p = p.take(np.random.default_rng(0).permutation(np.array(keep)))
    pos = {int(g): k for k, g in enumerate(sub_p.ids)}
    sub_rows = np.array([pos[int(g)] for g in p.ids[rows]])
    sub = assemble_rows(sub_p.points, sub_p.boundary, sub_p.ids, sub_rows, DOM, prob, sch,
                        p.spacing)
    assert np.allclose(sub.h, full.h, rtol=1e-14)
    assert np.allclose(sub.rhs, full.rhs, rtol=1e-11, atol=1e-11 * np.abs(full.rhs).max())
    # a subset that misses the farthest particle a row's h depends on changes that h
    far = np.max(full.reach)
    r = rows[np.argmax(full.reach)]
    cut = tree.query_ball_point(p.points[r], 0.6 * far)
    s_cut, _ = local_spacing(p.points[cut], p.ids[cut], DOM)
    s_all, _ = local_spacing(p.points, p.ids, DOM)
    assert s_cut[cut.index(r)] != s_all[r]


@pytest.mark.parametrize("layout", ["random", "graded", "clustered"])
def test_few_rows_get_the_whole_sets_spacing_from_the_points_near_them(layout, monkeypatch):
    """The rows a grown halo builds again (a band, a clump: few of the points) get s and
    the reach bit for bit as from every point, but local_spacing runs on a small subset
    (it took 1.5 s of a 10^6 run's 12.7 s stencil per rank on all own + halo points)."""
    from sphpetsc.discretisation import smoothing

    rng = np.random.default_rng(7)
    n = 100_000
    if layout == "random":
        pts = 0.001 + 0.998 * rng.random((n, 2))
    elif layout == "graded":
        t = rng.random(n)
        pts = np.column_stack([0.2 * t + 0.8 * t**2, rng.random(n)])
    else:  # 12 Gaussian clumps and a uniform background
        centres = rng.random((12, 2))
        pts = np.vstack([np.clip(centres[rng.integers(0, 12, 2 * n // 3)]
                                 + 0.03 * rng.standard_normal((2 * n // 3, 2)), 1e-3, 1 - 1e-3),
                         rng.random((n - 2 * n // 3, 2))])
    ids = rng.permutation(n).astype(np.int64)
    s_all, reach_all = local_spacing(pts, ids, DOM)
    sizes = []
    real = smoothing.local_spacing
    monkeypatch.setattr(smoothing, "local_spacing",
                        lambda p, *a, **k: sizes.append(len(p)) or real(p, *a, **k))
    band = np.flatnonzero(pts[:, 0] > 0.995)
    clump = np.flatnonzero(np.hypot(*(pts - 0.4).T) < 0.02)
    for rows in (band, clump):
        sizes.clear()
        s, reach = smoothing._rows_spacing(pts, ids, rows, DOM, 1)
        assert np.array_equal(s, s_all[rows]) and np.array_equal(reach, reach_all[rows])
        assert sizes and max(sizes) < 0.25 * n, sizes
    # many rows: the whole set, as before
    sizes.clear()
    rows = np.arange(0, n, 2)
    s, _ = smoothing._rows_spacing(pts, ids, rows, DOM, 1)
    assert sizes == [n] and np.array_equal(s, s_all[rows])


@pytest.mark.mpi
def test_local_rule_same_solution_on_1_2_3_ranks(tmp_path):
    """Graded particles on the L shape: the halo loop must grow the halo (the local h of a
    coarse particle depends on particles several mean spacings away)."""
    out = {}
    for n in (1, 2, 3):
        path = tmp_path / f"ranks{n}.json"
        run_mpi_json(n, "graded_local_ranks", path, timeout=300)
        out[n] = json.loads(path.read_text())
    ids1, u1, d1, _ = out[1]
    assert d1 < 0.1  # u3 on 1,500 strongly graded particles: 0.064 measured (GRADED_GAP)
    for n in (2, 3):
        ids, u, d, radius = out[n]
        assert ids == ids1
        assert np.max(np.abs(np.array(u) - np.array(u1))) <= 1e-10, n
        assert d == pytest.approx(d1, rel=1e-8)
        assert radius > 10  # the halo grew past its first guess (about 7 dx)


def test_graded_generate_exact_count_and_split_independent():
    dom = LShape()
    dens = corner_density(1.0)
    whole = generate(dom, 3000, "halton", seed=4, density=dens)
    assert whole.n_interior == 3000 and len(whole.interior) == 3000
    parts = [generate(dom, 3000, "halton", seed=4, density=dens, part=(r, 3)) for r in range(3)]
    assert np.array_equal(np.vstack([q.points[~q.boundary] for q in parts]), whole.interior)
    assert np.array_equal(np.vstack([q.points[q.boundary] for q in parts]),
                          whole.points[whole.boundary])
    assert np.array_equal(np.sort(np.concatenate([q.ids for q in parts])), np.sort(whole.ids))
    # graded: the corner quarter of radius 0.25 holds many more than its area share (1/48)
    r = np.hypot(*whole.interior.T)
    assert np.mean(r < 0.25) > 4 / 48
    # boundary particles follow the density: denser next to the re-entrant corner
    b = whole.points[whole.boundary]
    rb = np.hypot(*b.T)
    near, far = np.sort(rb[rb < 0.2]), np.sort(rb[(rb > 0.8) & (np.abs(b[:, 1]) < 1e-12)])
    assert np.median(np.diff(near)) < 0.5 * np.median(np.diff(far))
    assert np.all(np.abs(dom.distance(b)) < 1e-9)


@pytest.mark.parametrize("kwargs, match", [
    ({"layout": "grid", "density": lambda p: np.ones(len(p))}, "needs layout 'halton'"),
    ({"density": 0.5}, "density must be a function"),
    ({"density": lambda p: 2.0 * np.ones(len(p))}, r"must lie in \(0, 1\]"),
    ({"density": lambda p: np.ones(3)}, "one value per point"),
])
def test_graded_generate_bad_input(kwargs, match):
    with pytest.raises(ValueError, match=match):
        generate(DOM, 100, **{"layout": "halton", **kwargs})


@pytest.mark.parametrize("layout", ["halton", "grid", "jitter"])
def test_banded_h_is_the_global_one_on_ordered_particles(layout):
    """The banded rule leaves ordered sets' rows as the global rule's, bit for bit."""
    p = generate(DOM, 3000, layout, seed=1)
    rows = np.flatnonzero(~p.boundary)
    args = ("shrink", 2 * p.spacing, 2.0, 1.0)
    hb, _ = row_smoothing_lengths(p.points, p.ids, rows, DOM, "banded", *args)
    hg, _ = row_smoothing_lengths(p.points, p.ids, rows, DOM, "global", *args)
    assert np.array_equal(hb, hg)


def test_banded_h_follows_the_local_spacing_outside_the_band():
    """Outside [1/BAND, BAND]·dx the banded h is the local one moved by BAND, continuous."""
    from sphpetsc.discretisation.smoothing import BAND, banded_factor

    t = np.array([0.2, 1 / BAND, 0.9, 1.0, BAND, 2.0])
    assert np.allclose(banded_factor(t), [0.2 * BAND, 1.0, 1.0, 1.0, 1.0, 2.0 / BAND])
    rng = np.random.default_rng(3)
    pts = np.vstack([0.5 + 0.02 * rng.standard_normal((1500, 2)), rng.random((1500, 2))])
    pts = pts[(pts > 0.01).all(axis=1) & (pts < 0.99).all(axis=1)]
    ids = np.arange(len(pts), dtype=np.int64)
    rows = np.arange(len(pts))
    dx = 1 / np.sqrt(len(pts))
    args = ("shrink", 2 * dx, 2.0, 1.0)
    hb, _ = row_smoothing_lengths(pts, ids, rows, DOM, "banded", *args)
    hl, _ = row_smoothing_lengths(pts, ids, rows, DOM, "local", *args)
    dense = hl < 2 * dx / BAND
    assert dense.sum() > 1000  # the clump
    assert np.allclose(hb[dense], np.minimum(BAND * hl[dense], DOM.distance(pts[dense])))


def test_scheme_smoothing_field():
    assert get_scheme("lsq4").smoothing == "global"
    assert "smoothing" not in get_scheme("lsq4").as_dict()
    assert get_scheme("lsq").smoothing == get_scheme("lsq6p").smoothing == "banded"
    assert get_scheme("lsq", smoothing="local").as_dict()["smoothing"] == "local"
    with pytest.raises(ValueError, match="smoothing must be one of"):
        get_scheme("lsq", smoothing="adaptive")


def test_floor_rule_keeps_h_above_half_and_reproduces_linear_u():
    from sphpetsc.geometry.shapes import Disk

    dom = Disk(0.0, 0.0, 1.0)
    p = generate(dom, 1500, "halton", seed=3)
    sol = solve_serial(p, get_problem("u1"), get_scheme("lsq", boundary="floor"))
    assert sol.delta < 1e-11
    h0 = 2 * p.spacing
    assert sol.rows.h.min() >= 0.5 * h0 * (1 - 1e-12)
    shrunk = solve_serial(p, get_problem("u1"), get_scheme("lsq")).rows.h
    assert shrunk.min() < 0.1 * h0  # the paper's rule does shrink here
    with pytest.raises(ValueError, match="only a least-squares fit"):
        get_scheme("robust", boundary="floor")


def test_every_boundary_rule_of_a_scheme_has_its_smoothing_length():
    """schemes.BOUNDARY_RULES and smoothing.NEAR_BOUNDARY name the same rules."""
    from sphpetsc.discretisation.schemes import BOUNDARY_RULES
    from sphpetsc.discretisation.smoothing import NEAR_BOUNDARY

    assert set(NEAR_BOUNDARY) == set(BOUNDARY_RULES)
