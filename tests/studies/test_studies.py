"""The studies double as tests at small sizes: ``table1`` and a short ``convergence``,
through ``python -m sphpetsc`` under mpiexec, checked from their printed and CSV output."""

from __future__ import annotations

import argparse
import csv
import math
import re

import pytest
from conftest import run_mpi

from sphpetsc.discretisation.schemes import get_scheme
from sphpetsc.studies.convergence import counts_for, fit_orders
from sphpetsc.studies.table1 import PAPER_TABLE1, SOLUTIONS, U1_TOL

#: The package's default preset (table1 runs it too).
DEFAULT = get_scheme().name
SCHEMES = ("paper", "robust", "lsq", "lsq6", DEFAULT)

#: Our δ2–δ4 at the paper's largest count (228), bounded at about 3x the largest over the
#: seeds measured (table1 --seeds 2, 2 ranks, at 936e03d): lsq u2 5.9e-3/4.2e-3/2.6e-3
#: (grid/jitter/halton; 3.1e-3 on Halton at fb10e71), u3 1.2e-2/1.6e-2/2.4e-2, u4
#: 6.4e-5/6.9e-5/1.4e-4; lsq4p u3 1.05e-2/1.07e-2/9.0e-3, u4 1.5e-5/1.4e-5/1.3e-5 (at fb10e71,
#: 30 neighbours: u3 6.4e-3/7.3e-3/3.2e-3, u4 1.1e-5/4.4e-6/3.6e-6), and u2 at round-off
#: (≤ 1.2e-12: the quadratic is reproduced, so its bound is a round-off bound, 1e-10).
OUR_228 = {
    ("lsq", "grid"): (1.8e-2, 3.7e-2, 1.9e-4),
    ("lsq", "jitter"): (1.3e-2, 4.7e-2, 2.1e-4),
    ("lsq", "halton"): (9.3e-3, 7.5e-2, 4.2e-4),
    ("lsq4p", "grid"): (1e-10, 3.2e-2, 4.5e-5),
    ("lsq4p", "jitter"): (1e-10, 3.2e-2, 4.2e-5),
    ("lsq4p", "halton"): (1e-10, 2.7e-2, 4.0e-5),
}


def _read_csv(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


# ---------------------------------------------------------------------------- no MPI


def test_paper_table_constant_is_well_formed():
    """The package's copy of the paper's Table 1 (the tests compare against it, not against
    a file outside the repository): its five counts, four δ each, δ1 at round-off."""
    assert list(PAPER_TABLE1) == [19, 30, 67, 108, 228]
    for n, vals in PAPER_TABLE1.items():
        assert len(vals) == 4 and all(float(v) > 0 for v in vals), n
        assert float(vals[0]) < 1e-12, n  # u1 is linear: the paper's δ1 is round-off
    assert PAPER_TABLE1[228] == ("1.79E-14", "2.49E-03", "1.29E-02", "0.41E-02")


def _args(**kw):
    base = {"counts": None, "min_particles": 100, "max_particles": 409_600}
    return argparse.Namespace(**{**base, **kw})


def test_counts():
    assert counts_for(_args()) == [100 * 4**k for k in range(7)]
    assert counts_for(_args(max_particles=1_000_000))[-2:] == [409_600, 1_000_000]
    assert counts_for(_args(max_particles=500)) == [100, 400]
    assert counts_for(_args(counts=[50, 5000, 10**6], max_particles=10**5)) == [50, 5000]


def test_fit_orders_on_exact_data():
    rows = [{"scheme": "lsq", "layout": "grid", "solution": "u3", "status": "ok",
             "particles": n, "requested_particles": n, "delta": repr(3.0 / n),
             "l2_error": repr(1.0 / n**0.5), "seconds": "1", "iterations": 9}
            for n in (100, 400, 1600, 6400)]
    rows.append({"scheme": "lsq", "layout": "grid", "solution": "u3", "status": "diverged",
                 "particles": None, "requested_particles": 10, "delta": "", "l2_error": "",
                 "seconds": "1", "iterations": None})
    (o,) = fit_orders(rows, 3)
    assert o["order_delta"] == pytest.approx(2.0)
    assert o["order_l2"] == pytest.approx(1.0)
    assert (o["fit_min_particles"], o["fit_max_particles"], o["diverged"]) == (400, 6400, 1)


# ---------------------------------------------------------------------------- table1


@pytest.fixture(scope="module")
def table1(tmp_path_factory):
    out = tmp_path_factory.mktemp("table1")
    proc = run_mpi(2, ["-m", "sphpetsc", "table1", "--seeds", "2", "--output", str(out),
                       "--schemes", ",".join(SCHEMES)], timeout=900)
    return proc.stdout, out


def _printed_tables(stdout: str):
    """{(scheme, layout): {N: tokens}} from the printed tables."""
    tables, key = {}, None
    for line in stdout.splitlines():
        m = re.match(r"^scheme (\w+) .*, layout (\w+):", line)
        if m:
            key = (m.group(1), m.group(2))
            tables[key] = {}
            continue
        tok = line.split()
        if key and tok and tok[0].isdigit() and int(tok[0]) in PAPER_TABLE1:
            tables[key][int(tok[0])] = tok
        elif not line.strip():
            key = None
    return tables


@pytest.mark.slow
@pytest.mark.mpi
def test_table1_paper_column_is_the_papers(table1):
    stdout, _ = table1
    paper = PAPER_TABLE1
    tables = _printed_tables(stdout)
    assert set(tables) == {(s, lay) for s in SCHEMES for lay in ("grid", "jitter", "halton")}
    assert tables[("lsq6", "halton")][19][2] == "—"  # too few particles for 50 neighbours
    for key, rows in tables.items():
        assert list(rows) == list(paper), key
        for n, tok in rows.items():
            # N, placement, then (ours, paper) for δ1..δ4, then failed
            printed = tuple(tok[3:10:2])
            assert printed == paper[n], (key, n)
    assert "FRACTIONS" in stdout and "interior particles" in stdout


@pytest.mark.slow
@pytest.mark.mpi
def test_table1_u1_exact(table1):
    _, out = table1
    runs = _read_csv(out / "table1_runs.csv")
    u1 = [r for r in runs if r["solution"] == "u1"]
    # 5 counts × (5 schemes × (grid + 2 seeds × 2 scattered layouts) + fd5)
    assert len(u1) == 5 * (len(SCHEMES) * (1 + 2 + 2) + 1)
    singular, too_few = [], []
    for r in u1:
        if r["status"] == "too few":  # a degree-7 fit to 50 neighbours needs 50 particles
            too_few.append(r)
            continue
        if (r["scheme"], r["layout"]) == ("paper", "halton"):
            # the paper's nearest-3 rule: rows of particles next to ∂D vanish
            # (docs/results/table1/table1.md)
            singular.append(r)
            continue
        assert r["status"] == "ok", r
        assert float(r["delta"]) <= U1_TOL, r
    # the singular case is never passed off as exact: the solver refuses it
    assert singular and all(r["status"] != "ok" for r in singular)
    assert all(r["converged_reason"] == "SINGULAR_MATRIX" for r in singular), singular
    # too few for the fits' neighbours: lsq6's 50, and the default's (45 since 936e03d)
    assert too_few and "lsq6" in {r["scheme"] for r in too_few}
    assert {r["scheme"] for r in too_few} <= {"lsq6", DEFAULT}
    assert all(int(r["paper_particles"]) <= 30 for r in too_few), too_few


@pytest.mark.slow
@pytest.mark.mpi
def test_table1_our_deltas_at_228_are_bounded(table1):
    _, out = table1
    summary = _read_csv(out / "table1.csv")
    got = {(r["scheme"], r["layout"], r["solution"]): r for r in summary
           if r["paper_particles"] == "228"}
    for (scheme, layout), bounds in OUR_228.items():
        for sol, bound in zip(("u2", "u3", "u4"), bounds):
            r = got[(scheme, layout, sol)]
            assert r["failed"] == "0", r
            assert float(r["delta_max"]) < bound, (scheme, layout, sol, r["delta_max"], bound)


@pytest.mark.slow
@pytest.mark.mpi
def test_table1_fractions_check_and_files(table1):
    stdout, out = table1
    m = re.search(r"FD5 on a 15×15 grid: δ3 = (\S+)", stdout)
    assert m, stdout
    d3 = float(m.group(1))
    assert d3 == pytest.approx(1.29e-2, rel=0.03)  # the paper's 228-point value, as a fraction
    summary = _read_csv(out / "table1.csv")
    cols = {"scheme", "layout", "paper_particles", "particles", "solution", "delta_median",
            "delta_min", "delta_max", "paper_delta", "failed"}
    assert cols <= set(summary[0])
    lsq = {(int(r["paper_particles"]), r["solution"]): r for r in summary
           if r["scheme"] == "lsq" and r["layout"] == "halton"}
    for n in PAPER_TABLE1:
        for k, sol in enumerate(SOLUTIONS):
            r = lsq[(n, sol)]
            assert int(r["particles"]) == n  # halton: exactly the paper's count
            assert r["paper_delta"] == PAPER_TABLE1[n][k]
            assert float(r["delta_min"]) <= float(r["delta_median"]) <= float(r["delta_max"])
    md = (out / "table1.md").read_text()
    assert "| 228 | paper | ? | 1.79E-14 | 2.49E-03 | 1.29E-02 | 0.41E-02 | |" in md
    assert "FD5 on a 15×15 grid" in md


# ---------------------------------------------------------------------------- convergence


@pytest.mark.slow
@pytest.mark.mpi
def test_convergence_orders(tmp_path):
    out = tmp_path / "conv"
    proc = run_mpi(2, ["-m", "sphpetsc", "convergence", "--schemes", "lsq,fd5,p1fem,robust,paper",
                       "--layouts", "grid,halton", "--solutions", "u3", "--min-particles",
                       "400", "--max-particles", "25600", "--max-linear-particles", "1600",
                       "--output", str(out), "--quiet"], timeout=300)
    assert "Traceback" not in proc.stderr
    rows = _read_csv(out / "convergence.csv")
    for col in ("scheme", "layout", "solution", "particles", "delta", "l2_error",
                "iterations", "seconds", "status"):
        assert col in rows[0]
    assert {r["scheme"] for r in rows} == {"lsq", "fd5", "p1fem", "robust", "paper"}
    assert {r["layout"] for r in rows if r["scheme"] == "fd5"} == {"grid"}
    # same particles for the method and the baselines
    for n in ("400", "1600", "6400", "25600"):
        sizes = {(r["particles"], r["boundary_particles"]) for r in rows
                 if r["layout"] == "halton" and r["requested_particles"] == n
                 and r["status"] == "ok"}
        assert len(sizes) == 1, (n, sizes)
    # the paper's rule on Halton nodes diverges: recorded, with empty errors
    bad = [r for r in rows if r["status"] != "ok"]
    assert bad and all(r["scheme"] == "paper" and r["layout"] == "halton" for r in bad)
    assert all(r["delta"] == "" and (r["converged_reason"].startswith("DIVERGED")
                                     or r["converged_reason"] == "SINGULAR_MATRIX") for r in bad)
    orders = {(o["scheme"], o["layout"]): o for o in _read_csv(out / "orders.csv")}
    for lay in ("grid", "halton"):
        assert float(orders[("lsq", lay)]["order_delta"]) >= 1.8
        assert abs(float(orders[("p1fem", lay)]["order_delta"]) - 2) <= 0.2
        assert float(orders[("robust", lay)]["order_delta"]) < 0.5  # the plateau
    assert abs(float(orders[("fd5", "grid")]["order_delta"]) - 2) <= 0.2
    assert orders[("paper", "halton")]["order_delta"] == ""
    for name in ("orders.md", "convergence_u3.png", "work_precision.png"):
        assert (out / name).stat().st_size > 0, name


BAD = [
    (["table1", "--seeds", "0"], "--seeds"),
    (["table1", "--schemes", "paper,fast"], "'fast'"),
    (["table1", "--bogus"], "--bogus"),
    (["convergence", "--layouts", "hex"], "'hex'"),
    (["convergence", "--max-particles", "-5"], "--max-particles"),
    (["convergence", "--schemes", "lsq", "--counts", "1,x"], "--counts"),
]


@pytest.mark.mpi
@pytest.mark.parametrize("args,needle", BAD, ids=[" ".join(b[0]) for b in BAD])
def test_bad_study_flags(tmp_path, args, needle):
    proc = run_mpi(2, ["-m", "sphpetsc", *args], timeout=60, check=False, cwd=tmp_path)
    assert proc.returncode == 2
    mine = [ln for ln in proc.stderr.splitlines() if ln.startswith("sphpetsc: error:")]
    assert len(mine) == 1, proc.stderr
    assert needle in mine[0]
    assert "Traceback" not in proc.stderr
    assert list(tmp_path.iterdir()) == [], "bad input must leave no files"


def test_nan_is_not_an_order():
    rows = [{"scheme": "paper", "layout": "halton", "solution": "u2", "status": "diverged",
             "particles": None, "requested_particles": n, "delta": "", "l2_error": "",
             "seconds": "1", "iterations": None} for n in (100, 400, 1600)]
    rows[0].update(status="ok", particles=100, delta="0.5", l2_error="0.1")
    (o,) = fit_orders(rows, 3)
    # the finest three counts, not the finest three that converged: one point, no order
    assert math.isnan(o["order_delta"]) and o["fit_points"] == 1 and o["diverged"] == 2


def test_round_off_floor_leaves_the_fit():
    """Runs at δ ≤ FLOOR are round-off: the order comes from the runs above it (here an
    exact fourth order), and a series that is all floor reads "exact", not an order."""
    from sphpetsc.studies.convergence import FLOOR, orders_markdown

    def row(sol, n, d):
        return {"scheme": "lsq4", "layout": "halton", "solution": sol, "status": "ok",
                "particles": n, "requested_particles": n, "delta": repr(d),
                "l2_error": repr(d / 3), "seconds": "1", "iterations": 20}

    ns = (1_000, 4_000, 16_000, 64_000)
    # δ ∝ N^-2 = dx^4 down to 1e-9, then one run at the floor (no longer a slope of 4)
    u3 = [row("u3", n, 1e-3 * (1_000 / n) ** 2) for n in ns[:3]] + [row("u3", ns[3], FLOOR / 2)]
    u2 = [row("u2", n, 1e-13) for n in ns[:2]]
    orders = {o["solution"]: o for o in fit_orders(u3 + u2, 3)}
    assert orders["u3"]["order_delta"] == pytest.approx(4.0, abs=1e-9)
    assert orders["u3"]["fit_max_particles"] == 16_000 and orders["u3"]["at_floor"] == 1
    assert orders["u2"]["fit_points"] == 0 and orders["u2"]["at_floor"] == 2
    md = orders_markdown(list(orders.values()), ["u2", "u3"], 3, 2)
    assert "| lsq4 | halton | 1,000–16,000 | exact (δ ≤ 1e-11) | 4.00 (4.00) |" in md
