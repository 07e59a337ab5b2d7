"""Property-based tests (hypothesis): inputs nobody planned, on 1 to 4 ranks.

Random domains (rectangles of any aspect ratio, disks, thin and thick annuli, star-shaped
non-convex polygons with 0-2 holes, the L shape), random particle sets (uniform, clustered
as a mixture of Gaussians, SPH-like: a lattice with displacements up to 0.45 dx, graded
random, graded through ``generate(..., density=)``, the library's grid, particles within a
few 1e-9·dx of ∂D, near-duplicates, very few particles, a rank holding everything or
nothing; the generators are :mod:`sphpetsc.studies.particle_sets`), every preset and rank
counts 1-4.
The oracle: every scheme reproduces the linear u = x + y exactly, so each case must end in
one of two ways:

* a solution with δ ≤ 1e-8 on every rank;
* one clear error on every rank (a ``ValueError`` or ``RuntimeError`` whose message is one
  line, e.g. too few particles, duplicates, outside the domain, singular matrix). A failed
  solve (a ``SolverError`` other than ``SINGULAR_MATRIX``: a Krylov divergence, a direct
  solve that failed) is *not* one: the matrix was accepted and then not solved.

Never a hang, a NaN, a traceback from deep inside a library, one rank failing while the
others carry on, or a wrong answer. Serial cases run in-process
(:func:`sphpetsc.discretisation.serial.solve_serial`); MPI cases go to one long-lived ``mpiexec``
job per
rank count (a *worker* that solves case after case, so that a case costs a solve, not an
MPI start-up) and a case that does not answer within its time limit is a hang.

The quick profile here is derandomized (repeatable in CI) and draws at most a few hundred
particles. ``SPHPETSC_HYPOTHESIS_SEED=<int>`` (or ``=date``, today's date as YYYYMMDD)
makes it explore instead: the same number of cases from that seed, printed in pytest's
header, so a failure is repeatable. The strategies, the oracle and the workers live in
:mod:`sphpetsc.studies.properties`; ``benchmarks/properties_long.py`` runs the long profile
with them, and there 1 case in 5 of the uniform, clustered,
SPH-like and graded random sets has 2,000-50,000 particles. A fixed matrix of issue 17's
sets (every preset × set × built-in domain at 2,000 particles, a few at 8,000) runs here too,
with a minimum share per preset that must solve.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import MPI_ENV, ROOT, hypothesis_seed, note_mpiexec
from hypothesis import HealthCheck, given, settings
from hypothesis import seed as hseed
from hypothesis import strategies as st

from sphpetsc.studies import particle_sets
from sphpetsc.studies.properties import (
    DELTA_MAX,
    REFUSED,
    SCHEMES,
    Case,
    Worker,
    cases,
    domains,
    judge,
    make_domain,
    run_case,
    solve_one,
)

#: Where the saved reproducers and regression inputs live.
DATA = ROOT / "tests" / "data"


# --------------------------------------------------------------------------------------------
# the quick profile


@pytest.fixture(scope="module")
def workers(tmp_path_factory):
    base = tmp_path_factory.mktemp("workers")
    # each case a worker solves counts as an mpiexec use of the running test (the marker)
    ws = {n: Worker(n, base / f"ranks-{n}", env=MPI_ENV, on_use=note_mpiexec)
          for n in (2, 3, 4)}
    yield ws
    for w in ws.values():
        w.close()


#: The quick profile's seed: None replays the derandomized cases (CI); an integer (from
#: ``$SPHPETSC_HYPOTHESIS_SEED``, see conftest.hypothesis_seed) draws new ones.
SEED = hypothesis_seed()
QUICK = settings(max_examples=45, derandomize=SEED is None, deadline=None, database=None,
                 suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


def explore(test):
    """The quick profile's seed on a property test (nothing when derandomized)."""
    return test if SEED is None else hseed(SEED)(test)


@explore
@QUICK
@given(case=cases(ranks=st.just(1), large=False))
def test_serial_linear_exact_or_one_clear_error(case):
    defect, _ = run_case(case, {})
    assert defect is None, f"{case.describe()}: {defect}"


@pytest.mark.mpi
@explore
@settings(QUICK, max_examples=20)
@given(case=cases(ranks=st.integers(2, 4), max_n=200, large=False))
def test_mpi_linear_exact_or_one_clear_error(case, workers):
    defect, _ = run_case(case, workers)
    assert defect is None, f"{case.describe()}: {defect}"


@pytest.mark.mpi
def test_all_particles_on_rank0_solves_exactly(workers):
    """The README's allowed layout: rank 0 passes everything, rank 1 an empty array."""
    rng = np.random.default_rng(7)
    case = Case((0.0, 0.0, 2.0, 1.0), rng.uniform((0, 0), (2, 1), (300, 2)), "lsq", 2,
                np.zeros(300, dtype=np.int64), "uniform", "all_on_rank0")
    res = workers[2].solve(case)
    assert not isinstance(res, str), res
    assert [r["outcome"] for r in res] == ["solved", "solved"], res
    assert res[0]["delta"] <= DELTA_MAX


@pytest.mark.mpi
def test_bad_share_on_one_rank_fails_on_every_rank(workers):
    """One rank's particle outside the domain: every rank raises, none waits for ever."""
    pts = np.random.default_rng(8).uniform(0.1, 0.9, (200, 2))
    pts[150] = (1.5, 0.5)  # owned by rank 1
    owner = (np.arange(200) >= 100).astype(np.int64)
    case = Case((0.0, 0.0, 1.0, 1.0), pts, "lsq", 2, owner, "uniform", "blocks")
    res = workers[2].solve(case)
    assert not isinstance(res, str), res
    assert [r["outcome"] for r in res] == ["error", "error"], res
    assert "outside" in res[1]["message"]
    assert "rank 1" in res[0]["message"], res[0]["message"]
    assert judge(case, res) is None


def test_serial_reference_refuses_the_singular_paper_matrix():
    """Found by the properties: the paper's rule on 20 scattered particles (3 vanishing rows).

    The serial reference solve returned δ ≈ 12 for u = x + y; now both paths raise
    ``singular matrix: 3 row(s) of −Δ_h vanish`` (the one check, quality.check_singular_rows).
    """
    pts = np.random.default_rng(0).uniform(0, 1, (20, 2))
    res = solve_one((0.0, 0.0, 1.0, 1.0), pts, "paper")
    assert res["outcome"] == "error" and "singular" in res["message"], res


# --------------------------------------------------------------------------------------------
# regression inputs: each with the failure it reproduced (on the code before its fix, run
# again here on that commit's sphpetsc) and a check that today's outcome differs from it

#: Found by the long profile: 5 particles in a thin strip, paper, 3 ranks. At 14d1aad~1 it
#: hung (an allreduce that a rank without rows skipped: killed after 60 s), and its one
#: particle alone gave δ 0.99 for x + y (a vanishing row solved). The input is the 8-digit
#: copy kept by the earlier test, which still reproduces both on that code.
FEW_IN_A_STRIP = Case.load(DATA / "regressions" / "few_in_a_strip.npz")
#: Found by the long profile (seed 2): 3 particles whose paper rows are multiples of each
#: other (condition number 4.8e16): at bddeb6c~1 it was solved, δ 3.3 serially (2.2 on 3
#: ranks); the saved reproducer itself.
DEPENDENT_ROWS = Case.load(DATA / "properties_repro_seed2" / "defect-1.npz")


@pytest.mark.mpi
def test_few_particles_in_a_strip_on_3_ranks_is_refused_on_every_rank(workers):
    # was a hang; now one clear refusal on every rank (the default case bound is a hang
    # guard, not a speed check)
    res = workers[3].solve(FEW_IN_A_STRIP)
    assert isinstance(res, list), res
    assert [r["outcome"] for r in res] == ["error"] * 3, res
    assert all(r["reason"] == REFUSED and r["message"].startswith("singular matrix: 1 row")
               for r in res), res
    assert judge(FEW_IN_A_STRIP, res) is None


def test_one_particle_in_a_strip_is_refused_not_solved():
    # was δ 0.99 for x + y: the vanishing row of a rank's only row is now refused
    from mpi4py import MPI

    case = FEW_IN_A_STRIP
    res = [solve_one(case.bounds, case.interior[1:2], "paper", MPI.COMM_WORLD)]
    assert res[0]["outcome"] == "error" and res[0]["reason"] == REFUSED, res
    assert judge(case, res) is None, res


@pytest.mark.mpi
def test_dependent_rows_are_refused_serially_and_on_3_ranks(workers):
    # was δ 3.3 (serial) / 2.2 (3 ranks): now refused by the condition number, everywhere
    from mpi4py import MPI

    case = DEPENDENT_ROWS
    for res in ([solve_one(case.bounds, case.interior, "paper")],
                [solve_one(case.bounds, case.interior, "paper", MPI.COMM_WORLD)],
                workers[3].solve(case)):
        assert not isinstance(res, str), res
        # the rank that measured it raises SINGULAR_MATRIX, the others a RankError quoting it
        assert all(r["outcome"] == "error" and "condition number" in r["message"]
                   for r in res), res
        assert any(r["reason"] == REFUSED for r in res), res
        assert judge(case, res) is None


#: Every saved reproducer of the long profile (tests/data/properties_repro*), with what it
#: was when found. Each must now end acceptably under today's oracle (a Krylov divergence is
#: a defect now), and not the way it failed.
REPRODUCERS = {
    "properties_repro_seed0/defect-0.npz": "hang",
    "properties_repro_seed0/defect-1.npz": "wrong answer",  # δ 1.6
    "properties_repro_seed0/defect-2.npz": "uncaught IndexError",
    "properties_repro_seed1/defect-0.npz": "wrong answer",  # δ 0.97
    "properties_repro_seed1/defect-1.npz": "hang",
    "properties_repro_seed1/defect-2.npz": "uncaught IndexError",
    "properties_repro_seed2/defect-0.npz": "hang",  # a slow case, not a hang (17 s)
    "properties_repro_seed2/defect-1.npz": "wrong answer",  # δ 2.2
    "properties_repro/defect-0.npz": "wrong answer",  # δ 9.8e-8, cond 7.2e5
    **{f"properties_repro/diverged-{k}.npz": "diverged" for k in range(14)},
    "properties_repro_seed4_patched/defect-0.npz": "wrong answer",  # LU δ 7.8e-7, cond 4.5e11
}


def _reproducer_params():
    out = []
    for rel, was in REPRODUCERS.items():
        case = Case.load(DATA / rel)
        marks = [pytest.mark.mpi] if case.ranks > 1 else []
        out.append(pytest.param(rel, was, marks=marks, id=rel.replace("properties_repro", "r")))
    return out


@pytest.mark.parametrize("rel,was", _reproducer_params())
def test_saved_reproducer_no_longer_fails_as_it_did(rel, was, workers):
    case = Case.load(DATA / rel)
    defect, res = run_case(case, workers)
    assert res != "hang" and not (isinstance(res, str) and res.startswith("died")), res
    assert defect is None, f"{rel} ({case.describe()}), was {was}: {defect}"
    if was == "diverged":  # it is solved now, or refused before any solve
        assert res[0]["outcome"] == "solved" or res[0]["reason"] == REFUSED, res
    if was == "uncaught IndexError":
        assert all("IndexError" not in r.get("bases", ()) for r in res), res


def test_reproducer_table_lists_every_saved_file():
    saved = {str(f.relative_to(DATA)) for f in DATA.glob("properties_repro*/*.npz")}
    assert saved == set(REPRODUCERS)


def test_judge_catches_wrong_answers_and_disagreement():
    """The oracle itself: it must reject what the issue forbids."""
    case = Case((0, 0, 1, 1), np.zeros((1, 2)), "lsq")
    ok = {"outcome": "solved", "delta": 1e-12, "finite": True}
    assert judge(case, [ok]) is None
    assert "wrong answer" in judge(case, [dict(ok, delta=1e-3)])
    assert "NaN" in judge(case, [dict(ok, finite=False)])
    err = {"outcome": "error", "type": "IndexError", "bases": ["IndexError", "Exception"],
           "message": "index 3 is out of bounds", "where": "x\n  File a.py\nIndexError\n"}
    assert "uncaught IndexError" in judge(case, [err])
    clear = dict(err, type="ValueError", bases=["ValueError"], message="too few particles")
    assert judge(case, [clear, clear]) is None
    assert "disagree" in judge(case, [ok, clear])


# --------------------------------------------------------------------------------------------
# the strategies themselves


@explore
@settings(QUICK, max_examples=25)
@given(spec=domains(families=("polygon",)))
def test_random_polygons_are_valid_with_holes_well_inside(spec):
    """Star-shaped outer loops, holes inside and apart: the library accepts every one."""
    import shapely

    dom = make_domain(spec)
    assert len(dom.holes) == len(spec["holes"]) <= 2
    shell = shapely.Polygon(spec["outer"])
    assert shell.is_valid
    size = np.ptp(np.asarray(spec["outer"]), axis=0).max()
    for i, h in enumerate(spec["holes"]):
        hp = shapely.Polygon(h)
        assert shell.exterior.distance(hp) > 0.02 * size
        for h2 in spec["holes"][i + 1:]:
            assert hp.distance(shapely.Polygon(h2)) > 0
    assert dom.area == pytest.approx(shell.area - sum(shapely.Polygon(h).area
                                                      for h in spec["holes"]), rel=1e-12)


@explore
@settings(QUICK, max_examples=40)
@given(case=cases(ranks=st.just(1), max_n=60, large=False))
def test_drawn_particles_lie_in_the_domain_as_their_kind_says(case):
    """Every family's points are inside D; near-boundary ones within 1e-2·dx of ∂D, the
    others farther than 1e-6·dx of the requested count (1e-7·dx of the count drawn)."""
    dom = make_domain(case.domain, case.bounds)
    d = dom.distance(case.interior)
    dx = np.sqrt(dom.area / len(case.interior))
    assert np.all(d > 0), case.describe()
    if case.kind == "near_boundary":
        assert np.min(d) <= 1.01e-2 * dx
    elif case.kind != "near_duplicates":
        assert np.min(d) > 1e-7 * dx


def test_case_save_load_round_trip(tmp_path):
    spec = {"kind": "annulus", "cx": 0.5, "cy": -1.0, "r0": 0.2, "r1": 0.9}
    pts = np.array([[0.5, -0.5], [0.5, -0.7]])
    case = Case((-0.4, -1.9, 1.4, -0.1), pts, "lsq4p", 2, np.array([0, 1]), "few", "blocks",
                spec)
    case.save(tmp_path / "c.npz")
    back = Case.load(tmp_path / "c.npz")
    assert back.domain == spec and back.family == "annulus" and back.scheme == "lsq4p"
    assert np.array_equal(back.interior, pts) and list(back.owner) == [0, 1]
    assert make_domain(back.domain).distance(pts) == pytest.approx([0.3, 0.1])
    # cases saved before domains existed are rectangles
    old = Case.load(DATA / "properties_repro_seed1" / "defect-2.npz")
    assert old.domain is None and old.family == "rectangle"


# --------------------------------------------------------------------------------------------
# found with the domains: the moment-corrected presets on a lattice cut by ∂D


def _lattice_case(domain, n: int, scheme: str):
    """The library's own grid layout of ``domain``, u = x + y, assembled on one rank."""
    from mpi4py import MPI

    import sphpetsc
    from sphpetsc.problems.problem import Problem

    def lin(x, y):
        return x + y

    def zero(x, y):
        return np.zeros_like(x)

    parts = sphpetsc.make_particles(MPI.COMM_SELF, domain, n, layout="grid", seed=3)
    return sphpetsc.assemble(parts, Problem(f=zero, g=lin, exact=lin, name="x+y"),
                             sphpetsc.get_scheme(scheme))


def test_small_indefinite_lsq6_system_on_a_disk_lattice_is_solved_exactly():
    """lsq6 on the disk's grid of 600 particles: GMRES + BoomerAMG broke down on this
    indefinite system (DIVERGED_BREAKDOWN); a failed Krylov solve of a small system is now
    redone by LU, which gives x + y to round-off."""
    from sphpetsc.geometry.shapes import Disk

    system = _lattice_case(Disk(0.0, 0.0, 1.0), 600, "lsq6")
    assert system.solve().delta <= DELTA_MAX


def test_lsq4_rows_on_a_disk_lattice_keep_a_positive_diagonal():
    """On the disk's grid of 2,400 particles, 4 rows of lsq4's −Δ_h had a negative
    diagonal and 6 eigenvalues a negative real part (down to −3.3): BoomerAMG-preconditioned
    GMRES broke down (issue 17; a strict xfail until the issue-17 work made it pass)."""
    import scipy.sparse as sp

    from sphpetsc.geometry.shapes import Disk

    system = _lattice_case(Disk(0.0, 0.0, 1.0), 2400, "lsq4")
    ai, aj, av = system.A.getValuesCSR()
    diag = sp.csr_matrix((av, aj, ai)).diagonal()
    assert diag.min() > 0, f"{np.count_nonzero(diag <= 0)} rows with diagonal <= 0"


# --------------------------------------------------------------------------------------------
# issue 17's particle sets, fixed: every preset on every set in every built-in domain

#: The built-in domains of the matrix.
SET_DOMAINS = {
    "square": {"kind": "rectangle", "bounds": [0.0, 0.0, 1.0, 1.0]},
    "disk": {"kind": "disk", "cx": 0.0, "cy": 0.0, "r": 1.0},
    "annulus": {"kind": "annulus", "cx": 0.0, "cy": 0.0, "r0": 0.3, "r1": 1.0},
    "lshape": {"kind": "lshape", "size": 1.0},
}
#: Issue 17's shapes of the sets: 12 clumps and a background, the largest SPH displacement,
#: a quadratic grading.
SET_OPTIONS = {"clustered": {"k": 12, "background": 0.15, "width": 0.05},
               "sph_like": {"amp": 0.45}, "graded_random": {"g": 2.0}}
SET_N, SET_SEED = 2000, 17
#: The least share of the matrix's 20 sets (5 kinds × 4 domains) each preset must solve to
#: δ ≤ 1e-8 (the rest may only be refused as singular). Issue 17: every preset converges on
#: every set but paper, which is refused on scattered sets by design (measured: paper solves
#: 2 of 20, the SPH-like and grid sets of the square; the others 20 of 20).
MIN_SOLVED = {"paper": 0.1, **{s: 1.0 for s in SCHEMES if s != "paper"}}
_MATRIX: dict = {}


def set_case(scheme: str, kind: str, dname: str, n: int = SET_N, seed: int = SET_SEED,
             points: np.ndarray | None = None) -> Case:
    """One set of :data:`SET_DOMAINS` ``dname`` as a one-rank :class:`Case`."""
    spec = SET_DOMAINS[dname]
    dom = make_domain(spec)
    if points is None:
        points = particle_sets.draw(kind, dom, n, seed, **SET_OPTIONS.get(kind, {}))
    return Case(tuple(float(v) for v in dom.bounds), points, scheme, 1,
                np.zeros(len(points), dtype=np.int64), kind, "whole",
                None if spec["kind"] == "rectangle" else spec)


def matrix_outcome(scheme: str, kind: str, dname: str) -> tuple[Case, str | None, list]:
    """(case, defect, outcome) of one matrix entry, solved once per session."""
    key = (scheme, kind, dname)
    if key not in _MATRIX:
        case = set_case(scheme, kind, dname)
        _MATRIX[key] = (case, *run_case(case, {}))
    return _MATRIX[key]


MATRIX = [(s, k, d) for d in SET_DOMAINS for k in particle_sets.DRAWN_SETS for s in SCHEMES]


@pytest.mark.slow
@pytest.mark.parametrize("scheme,kind,dname", MATRIX, ids=["-".join(c) for c in MATRIX])
def test_issue17_set_is_solved_or_refused(scheme, kind, dname):
    case, defect, res = matrix_outcome(scheme, kind, dname)
    assert defect is None, f"{case.describe()}: {defect}"
    if scheme != "paper":  # issue 17: every preset but paper converges on every set
        assert res[0]["outcome"] == "solved", f"{case.describe()}: {res[0]}"


@pytest.mark.slow
@pytest.mark.parametrize("scheme", SCHEMES)
def test_share_of_issue17_sets_each_preset_solves(scheme):
    outs = [matrix_outcome(scheme, k, d) for d in SET_DOMAINS for k in particle_sets.DRAWN_SETS]
    solved = sum(res[0]["outcome"] == "solved" and defect is None for _, defect, res in outs)
    assert solved >= MIN_SOLVED[scheme] * len(outs), (scheme, solved, len(outs))


def _issue17_points(name: str) -> Case:
    """The sets issue 17 names, as it made them."""
    if name == "uniform-8000-rng3":  # numpy default_rng(3), 0.001 + 0.998·random
        pts = 0.001 + 0.998 * np.random.default_rng(3).random((8000, 2))
        return set_case("lsq4p", "uniform", "square", points=pts)
    if name == "uniform-20000-rng1":
        pts = 0.001 + 0.998 * np.random.default_rng(1).random((20000, 2))
        return set_case("lsq4p", "uniform", "square", points=pts)
    if name == "graded-30000":  # x = 0.2 s + 0.8 s², y uniform
        s, y = np.random.default_rng(4).random((2, 30000)) * 0.998 + 0.001
        return set_case("lsq4p", "graded_random", "square",
                        points=np.column_stack([0.2 * s + 0.8 * s**2, y]))
    if name == "clustered-20000":
        return set_case("lsq4p", "clustered", "square", n=20000, seed=5)
    if name == "sph_like-20000":
        return set_case("lsq4p", "sph_like", "square", n=20000, seed=5)
    raise ValueError(name)


#: Sets from issue 17's table: on fb10e71 (before its fix) the default lsq4p diverged on
#: each (DIVERGED_BREAKDOWN after 100 iterations), except the SPH-like set, which it solved.
ISSUE17_SETS = ("uniform-8000-rng3", "uniform-20000-rng1", "graded-30000",
                "clustered-20000", "sph_like-20000")


@pytest.mark.slow
@pytest.mark.parametrize("name", ISSUE17_SETS)
@pytest.mark.parametrize("scheme", ["lsq4p", "lsq"])
def test_issue17_named_sets_solve(name, scheme):
    case = _issue17_points(name)
    case.scheme = scheme
    defect, res = run_case(case, {})
    assert defect is None, f"{name} {scheme}: {defect}"
    assert res[0]["outcome"] == "solved", res[0]


@pytest.mark.slow
@pytest.mark.parametrize("dname", ["disk", "annulus"])
@pytest.mark.parametrize("scheme", ["lsq4", "lsq6", "lsq6p"])
def test_issue17_library_grid_in_curved_domains_solves(scheme, dname):
    """Issue 17: lsq4, lsq6 and lsq6p diverged on the library's own grid inside a disk or an
    annulus at 600-2,400 particles (negative diagonals)."""
    case = set_case(scheme, "lattice", dname, n=2400)
    defect, res = run_case(case, {})
    assert defect is None, f"{case.describe()}: {defect}"
    assert res[0]["outcome"] == "solved", res[0]
