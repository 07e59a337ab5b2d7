"""The baselines: 5-point finite differences and P1 finite elements
(sphpetsc.discretisation.baselines)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.spatial import cKDTree

from sphpetsc.discretisation.baselines import BASELINES, Baseline, fd5_rows, p1fem_rows
from sphpetsc.geometry.shapes import UnitSquare
from sphpetsc.particles.layouts import generate
from sphpetsc.problems.errors import delta
from sphpetsc.problems.problem import Problem, get_problem

# u = x² + 2y² − xy + x: a full quadratic, Δu = 6
QUADRATIC = Problem.from_solution(
    lambda x, y: x**2 + 2 * y**2 - x * y + x, lambda x, y: np.full_like(x, 6.0), "quadratic"
)

_CACHE: dict = {}


def particles(n, layout="grid"):
    key = (n, layout)
    if key not in _CACHE:
        _CACHE[key] = generate(UnitSquare(), n, layout)
    return _CACHE[key]


def serial_system(name, parts, problem, **options):
    """The N × N system over all interior particles, as
    sphpetsc.discretisation.serial.assemble_serial."""
    rows = np.flatnonzero(~parts.boundary)
    lr = Baseline(name).local_rows(parts.points, parts.boundary, parts.ids, rows, problem,
                       parts.spacing, **options)
    assert np.all(~parts.boundary[lr.indices])
    mat = lr.to_scipy(len(parts))[:, rows].tocsr()
    return mat, lr


def solve(name, parts, problem, **options):
    mat, lr = serial_system(name, parts, problem, **options)
    u = spla.spsolve(mat.tocsc(), lr.rhs)
    return delta(u, problem.exact_values(parts.points[lr.rows]))


def order(name, layout, solution, n1=1600, n2=6400):
    p1, p2 = particles(n1, layout), particles(n2, layout)
    prob = get_problem(solution)
    d1, d2 = solve(name, p1, prob), solve(name, p2, prob)
    return np.log(d1 / d2) / np.log(p1.spacing / p2.spacing)


# --------------------------------------------------------------------------- structure


@pytest.mark.parametrize("name,layout", [("fd5", "grid"), ("p1fem", "grid"), ("p1fem", "halton")])
def test_rows_have_the_local_rows_form(name, layout):
    parts = particles(400, layout)
    rows = np.flatnonzero(~parts.boundary)[::3]
    lr = Baseline(name).local_rows(parts.points, parts.boundary, parts.ids, rows,
                       get_problem("u3"), parts.spacing)
    assert np.array_equal(lr.rows, rows)
    assert len(lr.indptr) == len(rows) + 1 and lr.indptr[0] == 0
    assert lr.indices.dtype == np.int64 and lr.indptr.dtype == np.int64
    assert np.all(~parts.boundary[lr.indices])  # boundary columns moved to rhs
    for k in range(len(rows)):
        cols = lr.indices[lr.indptr[k]:lr.indptr[k + 1]]
        assert np.all(np.diff(cols) > 0)  # sorted, no duplicates
    mat = lr.to_scipy(len(parts))
    diag = mat[np.arange(len(rows)), rows].A1
    assert np.all(diag > 0)  # A = −Δ_h: positive diagonal
    off = mat.copy()
    off[np.arange(len(rows)), rows] = 0.0
    # off-diagonals ≤ 0: FD5 by construction; P1 because an interior edge of a Delaunay
    # triangulation has opposite angles summing to ≤ π, so −(cot α + cot β)/2 ≤ 0
    assert off.max() <= 1e-12 * diag.max()
    assert lr.rhs.shape == lr.h.shape == lr.reach.shape == (len(rows),)
    assert np.all(lr.h > 0) and np.all(lr.reach >= lr.h)


def test_p1fem_matrix_is_symmetric_and_fd5_is_its_grid_form():
    parts = particles(400, "grid")
    prob = get_problem("u3")
    kfem, _ = serial_system("p1fem", parts, prob)
    kfd, _ = serial_system("fd5", parts, prob)
    assert abs(kfem - kfem.T).max() <= 1e-13
    # on a square lattice the P1 stiffness is the 5-point stencil times dx², whichever
    # diagonal splits each square (the hypotenuse couplings are zero)
    diff = kfem - kfd * parts.spacing**2
    assert abs(diff).max() <= 1e-12
    assert kfd.nnz == 5 * 400 - 4 * 20
    assert kfem.nnz == kfd.nnz  # the zero hypotenuse couplings are not stored


def test_fd5_interior_row_is_the_textbook_stencil():
    parts = particles(100, "grid")  # 10 × 10, dx = 1/11
    i = 5 * 10 + 4  # an interior particle away from ∂D
    lr = fd5_rows(parts.points, parts.boundary, parts.ids, np.array([i]), get_problem("u3"),
                  parts.spacing)
    dx = 1.0 / 11
    cols = lr.indices
    assert list(cols) == [i - 10, i - 1, i, i + 1, i + 10]
    np.testing.assert_allclose(lr.data * dx**2, [-1, -1, 4, -1, -1], rtol=1e-12)
    assert lr.h[0] == pytest.approx(dx, rel=1e-12)
    assert lr.reach[0] == pytest.approx(1.01 * dx, rel=1e-12)
    assert lr.rhs[0] == pytest.approx(-get_problem("u3").rhs(parts.points[[i]])[0], rel=1e-14)


# --------------------------------------------------------------------------- FD5


def test_fd5_reproduces_linear_to_round_off():
    assert solve("fd5", particles(400), get_problem("u1")) < 1e-12


def test_fd5_is_exact_for_a_quadratic():
    assert solve("fd5", particles(400), QUADRATIC) < 1e-12


def test_fd5_paper_grid_15x15():
    # METHOD.md: 5-point FD on a 15 × 15 interior grid gives δ3 ≈ 1.30e-2
    parts = particles(225)
    assert parts.n_interior == 225
    assert solve("fd5", parts, get_problem("u3")) == pytest.approx(1.30e-2, rel=0.05)


def test_fd5_second_order_u3():
    assert 1.8 <= order("fd5", "grid", "u3") <= 2.2


@pytest.mark.parametrize("layout", ["halton", "jitter"])
def test_fd5_refuses_scattered_particles(layout):
    parts = particles(400, layout)
    msg = r"fd5 needs particles on a regular grid \(layout 'grid'\)"
    with pytest.raises(ValueError, match=msg):
        fd5_rows(parts.points, parts.boundary, parts.ids, np.flatnonzero(~parts.boundary),
                 get_problem("u1"), parts.spacing)


def test_fd5_refuses_a_grid_with_a_missing_neighbour():
    parts = particles(400)
    keep = np.ones(len(parts), dtype=bool)
    keep[10 * 20 + 10] = False  # a hole in the lattice: its 4 neighbours lose one arm
    sub = parts.take(keep)
    with pytest.raises(ValueError, match="fd5 needs particles on a regular grid"):
        fd5_rows(sub.points, sub.boundary, sub.ids, np.flatnonzero(~sub.boundary),
                 get_problem("u1"), sub.spacing)


# --------------------------------------------------------------------------- P1 FEM


@pytest.mark.parametrize("layout", ["grid", "jitter", "halton"])
def test_p1fem_reproduces_linear(layout):
    assert solve("p1fem", particles(400, layout), get_problem("u1")) < 1e-10


@pytest.mark.parametrize("layout", ["grid", "halton"])
@pytest.mark.parametrize("solution", ["u3", "u4"])
def test_p1fem_second_order(layout, solution):
    # max-norm δ; on these layouts it is clean enough (measured 1.9–2.1)
    assert 1.7 <= order("p1fem", layout, solution) <= 2.3


def test_p1fem_lumped_and_consistent_agree_for_constant_f():
    # M f = lumped(M) f when f is constant (the lumped mass is the row sum)
    parts = particles(400, "halton")
    rows = np.flatnonzero(~parts.boundary)
    a = p1fem_rows(parts.points, parts.boundary, parts.ids, rows, QUADRATIC, parts.spacing)
    b = p1fem_rows(parts.points, parts.boundary, parts.ids, rows, QUADRATIC, parts.spacing,
                   rhs="lumped")
    np.testing.assert_allclose(a.rhs, b.rhs, rtol=1e-12, atol=1e-15)
    # and they differ for a varying f
    prob = get_problem("u3")
    a = p1fem_rows(parts.points, parts.boundary, parts.ids, rows, prob, parts.spacing)
    b = p1fem_rows(parts.points, parts.boundary, parts.ids, rows, prob, parts.spacing,
                   rhs="lumped")
    assert np.max(np.abs(a.rhs - b.rhs)) > 1e-3 * np.max(np.abs(a.rhs))


def test_p1fem_load_integrates_f():
    # with f ≡ 1 and g ≡ 0 the loads of all nodes sum to −|D|; the interior rows hold
    # −(|D| − the boundary nodes' share), which lies between −|D| and −|D|·(1 − 3·perimeter·dx)
    parts = particles(1600, "halton")
    one = Problem(f=lambda x, y: np.ones_like(x), g=lambda x, y: np.zeros_like(x))
    rows = np.flatnonzero(~parts.boundary)
    for mode in ("consistent", "lumped"):
        lr = p1fem_rows(parts.points, parts.boundary, parts.ids, rows, one, parts.spacing,
                        rhs=mode)
        total = -lr.rhs.sum()
        assert 1.0 - 4 * 4 * parts.spacing < total < 1.0


def test_bad_names():
    parts = particles(100)
    rows = np.flatnonzero(~parts.boundary)
    with pytest.raises(ValueError, match="baseline must be one of"):
        Baseline("fd9")
    with pytest.raises(ValueError, match="rhs must be one of"):
        p1fem_rows(parts.points, parts.boundary, parts.ids, rows, get_problem("u1"),
                   parts.spacing, rhs="diagonal")
    with pytest.raises(ValueError, match="interior"):
        fd5_rows(parts.points, parts.boundary, parts.ids, np.flatnonzero(parts.boundary),
                 get_problem("u1"), parts.spacing)
    assert BASELINES == ("fd5", "p1fem")


# --------------------------------------------------------------------------- subset invariance


def _by_id(lr, ids, n_ids):
    """The rows as a matrix indexed by global ids, and rhs/h/reach keyed by row id."""
    counts = np.diff(lr.indptr)
    rid = ids[lr.rows]
    mat = sp.csr_matrix((lr.data, (np.repeat(rid, counts), ids[lr.indices])),
                        shape=(n_ids, n_ids))
    order = np.argsort(rid)
    return mat, rid[order], lr.rhs[order], lr.h[order], lr.reach[order]


@pytest.mark.parametrize("name,layout", [("p1fem", "grid"), ("p1fem", "halton"),
                                         ("fd5", "grid")])
def test_rows_from_the_reach_subset_equal_rows_from_all(name, layout):
    parts = particles(1600, layout)
    prob = get_problem("u4")
    n_ids = parts.n_interior + parts.n_boundary
    interior = np.flatnonzero(~parts.boundary)
    pts = parts.points
    # rows in a band along ∂D and a blob inside: both kinds of neighbourhood
    chosen = interior[(pts[interior, 0] < 0.12) | (np.hypot(*(pts[interior] - 0.6).T) < 0.1)]
    full = Baseline(name).local_rows(pts, parts.boundary, parts.ids, chosen, prob, parts.spacing)
    tree = cKDTree(pts)
    near = tree.query_ball_point(pts[chosen], r=full.reach)
    keep = np.unique(np.concatenate([np.asarray(k, dtype=np.int64) for k in near]))
    assert len(keep) < 0.5 * len(parts)  # a real subset
    # shuffle the storage order too: rows must not depend on it
    keep = np.random.default_rng(1).permutation(keep)
    sub = parts.take(keep)
    pos = np.full(len(parts), -1, dtype=np.int64)
    pos[keep] = np.arange(len(keep))
    part = Baseline(name).local_rows(sub.points, sub.boundary, sub.ids, pos[chosen], prob,
                         sub.spacing)
    a, b = _by_id(full, parts.ids, n_ids), _by_id(part, sub.ids, n_ids)
    scale = abs(a[0]).max()
    assert abs(a[0] - b[0]).max() <= 1e-12 * scale
    assert a[0].nnz == b[0].nnz
    assert np.array_equal(a[1], b[1])
    for x, y in zip(a[2:], b[2:]):
        np.testing.assert_allclose(x, y, rtol=1e-12, atol=1e-12 * np.max(np.abs(x)))


@pytest.mark.parametrize("layout", ["grid", "halton"])
def test_p1fem_reach_is_tight(layout):
    # the subset test above can fail: the particles at distance ``reach`` matter — without
    # them (everything else kept) every row changes
    parts = particles(1600, layout)
    prob = get_problem("u4")
    interior = np.flatnonzero(~parts.boundary)
    chosen = interior[::40]
    full = p1fem_rows(parts.points, parts.boundary, parts.ids, chosen, prob, parts.spacing)
    tree = cKDTree(parts.points)
    n_ids = parts.n_interior + parts.n_boundary
    for k, i in enumerate(chosen):
        ring = tree.query_ball_point(parts.points[i], r=full.reach[k])
        d = np.hypot(*(parts.points[ring] - parts.points[i]).T)
        far = np.asarray(ring)[d > (1 - 1e-6) * full.reach[k]]
        assert 1 <= len(far) <= 4
        keep = np.setdiff1d(np.arange(len(parts)), far)
        sub = parts.take(keep)
        j = np.searchsorted(keep, i)
        part = p1fem_rows(sub.points, sub.boundary, sub.ids, np.array([j]), prob, sub.spacing)
        one = Baseline("p1fem").local_rows(parts.points, parts.boundary, parts.ids, np.array([i]),
                            prob, parts.spacing)
        a, b = _by_id(one, parts.ids, n_ids), _by_id(part, sub.ids, n_ids)
        changed = abs(a[0] - b[0]).max() > 1e-6 * abs(a[0]).max() or abs(a[2] - b[2]).max() > 0
        assert changed, f"row {i}: reach is not tight"


# --------------------------------------------------------------------------- a coefficient k


def test_p1fem_takes_k_at_the_centroid():
    """A constant k scales the stiffness (k = 2 with f: the solution of k = 1 with f/2), and
    a smooth k keeps the second order (u = x² + y sin x, k = 1 + x y / 2; the halton
    layout)."""
    parts = particles(1600, "halton")
    quad = QUADRATIC
    halved = Problem(f=lambda x, y: 0.5 * quad.rhs(np.c_[x, y]), g=quad.g, exact=quad.exact)
    mat1, lr1 = serial_system("p1fem", parts, halved)
    mat2, lr2 = serial_system("p1fem", parts, Problem(f=quad.f, g=quad.g, exact=quad.exact,
                                                      k=2.0))
    np.testing.assert_allclose(mat2.toarray(), 2 * mat1.toarray(), rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(lr2.rhs, 2 * lr1.rhs, rtol=1e-13, atol=1e-13)
    smooth = Problem(exact="x**2 + y*sin(x)", k="1 + x*y/2")
    d = [solve("p1fem", particles(n, "halton"), smooth) for n in (1600, 6400)]
    assert np.log2(d[0] / d[1]) > 1.7  # measured 2.2 (δ 1.6e-4 → 3.5e-5)


def test_p1fem_inclusion_on_a_mesh_that_follows_the_jump():
    """k = 10 in r < ½, 1 outside, in the unit disk, f = 0, g = x (the page's k inclusion):
    on Halton particles with a ring on r = ½ (those within ½ dx of it or of ∂D removed) P1
    with k at the centroids is second order against the exact solution (measured δ 1.7e-4
    at 12,500, 5.9e-5 at 50,000)."""
    from mpi4py import MPI

    import sphpetsc

    a, b, c = 8 / 35, 44 / 35, -9 / 35  # u = a x inside, (b + c/r²) x outside
    problem = Problem(f="0", g="x", k="1 + 9*step(0.25 - x**2 - y**2)",
                      exact=f"{a}*x*step(0.25 - x**2 - y**2) + ({b}*x + {c}*x/(x**2 + y**2))"
                            "*step(x**2 + y**2 - 0.25)")
    errs = []
    for n in (3000, 12000):
        parts = sphpetsc.make_particles(MPI.COMM_SELF, sphpetsc.Disk(0, 0, 1), n)
        pts, bnd, dx = parts.points, parts.boundary, parts.spacing
        r = np.hypot(*pts.T)
        keep = bnd | ((np.abs(r - 0.5) > 0.5 * dx) & (r < 1 - 0.5 * dx))
        m = int(np.ceil(np.pi / dx))
        th = 2 * np.pi * np.arange(m) / m
        nodes = np.vstack([pts[keep], 0.5 * np.c_[np.cos(th), np.sin(th)]])
        boundary = np.r_[bnd[keep], np.zeros(m, dtype=bool)]
        rows = np.flatnonzero(~boundary)
        lr = p1fem_rows(nodes, boundary, np.arange(len(nodes)), rows, problem, dx)
        u = spla.spsolve(lr.to_scipy(len(nodes))[:, rows].tocsc(), lr.rhs)
        errs.append(delta(u, problem.exact_values(nodes[rows])))
    assert errs[1] < 5e-4  # measured 7.5e-4 → 1.7e-4 (order 2.1)
    assert np.log2(errs[0] / errs[1]) > 1.5
