"""Rank invariance: 1, 2, 3 and 4 ranks agree to 1e-10 by global id.

A quick subset of ``benchmarks/rank_invariance.py`` (read back from the written files):
every preset on the rectangle (``paper`` on the grid layout only), and the least-squares
presets and ``robust`` on scattered particles in the geometry domains (the plate with two
holes, a disk, an annulus, the L shape). ``robust`` on a lattice was a defect (Qhull re-
split grid cells whose per-id offsets nearly cancel by the local point order, 1e-3 between
rank counts): the tests below hold it fixed (faces cocircular to round-off re-triangulated
by global id), as well as ``robust`` on curved boundaries, which it once refused. The full
table with 7 ranks is ``benchmarks/rank_invariance.py`` →
``docs/results/rank_invariance/rank_invariance.md``; the tests run it as a command.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest
from conftest import ROOT

#: The benchmark whose command line these tests drive (a script, not an importable module).
SCRIPT = ROOT / "benchmarks" / "rank_invariance.py"


def _script(*args: str, timeout: float) -> subprocess.CompletedProcess:
    # env: os.environ, not the C environment, where an MPI initialised in this process
    # (the serial tests below) left its singleton's variables for a child mpiexec to trip on
    return subprocess.run([sys.executable, str(SCRIPT), *args], capture_output=True,
                          text=True, timeout=timeout, env=dict(os.environ))


def _listing() -> dict:
    """The benchmark's CASES (as tuples) and DOMAINS (``--list``)."""
    proc = _script("--list", timeout=120)
    assert proc.returncode == 0, proc.stderr
    got = json.loads(proc.stdout)
    return {"cases": [tuple(c) for c in got["cases"]], "domains": got["domains"]}


def compare(cases: list[tuple[str, str, str]], ranks: list[int], n: int, folder) -> list[dict]:
    """The benchmark's rows (its ``--output``'s ``.json``) for these cases and rank counts.

    The benchmark exits 1 when a case is not rank invariant: the rows say which, so only a
    run that wrote no rows fails here.
    """
    page = folder / "ri.md"
    proc = _script("--ranks", *map(str, ranks), "--particles", str(n),
                   "--cases", *[":".join(c) for c in cases], "--output", str(page),
                   timeout=3600)
    if proc.returncode not in (0, 1) or not page.with_suffix(".json").exists():
        pytest.fail(f"benchmarks/rank_invariance.py failed (rc {proc.returncode}):\n"
                    f"{proc.stdout[-2000:]}\n{proc.stderr[-4000:]}", pytrace=False)
    return json.loads(page.with_suffix(".json").read_text())["rows"]


RANKS = [1, 2, 3, 4]
N = 600
#: The quick subset: every preset, and every geometry domain once.
QUICK = [("paper", "grid", "rectangle"), ("robust", "grid", "rectangle"),
         ("robust", "halton", "rectangle"), ("lsq", "grid", "rectangle"),
         ("lsq", "halton", "rectangle"), ("lsq4", "halton", "rectangle"),
         ("lsq6", "grid", "rectangle"), ("robust", "halton", "plate"),
         ("lsq", "halton", "annulus"), ("lsq4", "halton", "disk"),
         ("lsq4p", "grid", "rectangle"), ("lsq6p", "halton", "rectangle"),
         ("lsq6", "halton", "lshape")]


@pytest.fixture(scope="module")
def rows(tmp_path_factory):
    return compare(QUICK, RANKS, N, tmp_path_factory.mktemp("ranks"))


def test_quick_subset_covers_every_preset_and_domain():
    from sphpetsc.discretisation.schemes import PRESETS

    listing = _listing()
    assert set(QUICK) <= set(listing["cases"])
    assert {c[0] for c in QUICK} == set(PRESETS)
    assert {c[2] for c in QUICK} == set(listing["domains"])
    assert {c[0] for c in listing["cases"]} == set(PRESETS)


@pytest.mark.slow
@pytest.mark.mpi
def test_every_case_and_rank_count_ran(rows):
    got = {(r["scheme"], r["layout"], r["domain"], r["ranks"]) for r in rows}
    assert got == {(*c, n) for c in QUICK for n in RANKS}


@pytest.mark.slow
@pytest.mark.mpi
def test_same_ids_and_values_on_every_rank_count(rows):
    for r in rows:
        assert r["same_ids"], r
        assert r["max_diff"] <= 1e-10, r


@pytest.mark.slow
@pytest.mark.mpi
def test_same_matrix_and_accuracy_on_every_rank_count(rows):
    for case in QUICK:
        mine = [r for r in rows if (r["scheme"], r["layout"], r["domain"]) == case]
        nnz = np.array([r["nonzeros"] for r in mine])
        if case[:2] == ("robust", "grid"):
            # on a lattice, quadrature points land on triangle edges: a coefficient that is
            # 0 up to round-off is stored or not depending on the halo
            assert np.ptp(nnz) <= 1e-3 * nnz.max(), mine
        else:
            assert np.ptp(nnz) == 0, mine  # the same rows on every rank count
        deltas = np.array([r["delta"] for r in mine])
        assert np.all(np.isfinite(deltas)) and 0 < deltas.min()
        # the values agree to 1e-10 (above), so δ = max|error| / max|u| does too
        assert np.ptp(deltas) <= 1e-9 * deltas.max() + 1e-10, mine


@pytest.mark.slow
@pytest.mark.mpi
def test_rank_counts_really_differ(rows):
    """Guard against comparing a run with itself: every rank owned points in the file."""
    for r in rows:
        assert r["ranks_in_file"] == r["ranks"], r
        assert r["points"] > N


@pytest.mark.slow
@pytest.mark.mpi
def test_robust_on_a_lattice_is_rank_invariant_at_4000(tmp_path):
    """Found by benchmarks/rank_invariance.py: 1 and 2 ranks differed by about 1e-3 here."""
    rows = compare([("robust", "grid", "rectangle")], [1, 2], 4000, tmp_path)
    assert rows[1]["same_ids"]
    assert rows[1]["max_diff"] <= 1e-10, rows[1]


# --------------------------------------------------------------------------------------------
# the Delaunay rule on a rank's share, serially (the cause of the defects above)


def _local_sets_disagree(domain, n: int) -> int:
    """Triangles of the Delaunay rule built on a left or right share of the particles (as
    a rank's own + halo set) whose circumdisk lies well inside the share, that the rule
    built on all particles does not have."""
    from mpi4py import MPI

    import sphpetsc
    from sphpetsc.fit.interpolation import DelaunayInterpolator

    p = sphpetsc.make_particles(MPI.COMM_SELF, domain, n, layout="grid", seed=3)
    pts, ids = p.points, p.ids

    def triangles(mask):
        d = DelaunayInterpolator(pts[mask], ids[mask], p.spacing, bounds=domain.bounds)
        simp = getattr(d, "simplices", d.tri.simplices)
        return d, np.sort(ids[mask][simp], axis=1)

    _, all_tri = triangles(np.ones(len(pts), dtype=bool))
    whole = {tuple(t) for t in all_tri}
    x0, _, x1, _ = domain.bounds
    bad = 0
    for cut in np.linspace(x0 + 0.2 * (x1 - x0), x1 - 0.2 * (x1 - x0), 7):
        for side in (1.0, -1.0):
            d, tri = triangles(side * pts[:, 0] < side * cut)
            far = side * (d.center[:, 0] + side * d.radius) < side * cut - 2 * p.spacing
            bad += sum(tuple(t) not in whole for t, ok in zip(tri, far) if ok)
    return bad


@pytest.mark.parametrize("spec", ["rectangle", "disk"])
def test_delaunay_triangles_do_not_depend_on_the_local_share(spec):
    from sphpetsc.geometry.specs import domain_from_spec

    spec_text = _listing()["domains"][spec]
    assert _local_sets_disagree(domain_from_spec(spec_text), 4000) == 0


def test_robust_runs_on_a_disk_and_is_exact_for_linear_u():
    from mpi4py import MPI

    import sphpetsc
    from sphpetsc.problems.problem import Problem

    def lin(x, y):
        return 2 * x - y

    def zero(x, y):
        return np.zeros_like(x)

    domain = sphpetsc.Disk(0.3, -0.2, 1.1)
    parts = sphpetsc.make_particles(MPI.COMM_SELF, domain, 600, layout="halton", seed=3)
    sol = sphpetsc.solve(parts, Problem(f=zero, g=lin, exact=lin, name="2x-y"),
                         sphpetsc.get_scheme("robust"))
    assert sol.delta < 1e-9
