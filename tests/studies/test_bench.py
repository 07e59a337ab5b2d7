"""``sphpetsc bench``: it completes and reports every stage (no timed assertions), its
report and merge logic, the time-to-accuracy search, and the targets script."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import time

import numpy as np
import pytest
from conftest import ROOT, run_mpi

from sphpetsc.io.output import read_solution
from sphpetsc.studies import bench
from sphpetsc.studies.bench import accuracy, amg, measure, report


@pytest.fixture(scope="module")
def small_bench(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("bench")
    summ, table, plot = tmp / "bench.json", tmp / "bench.md", tmp / "stages.png"
    proc = run_mpi(2, ["-m", "sphpetsc", "bench", "--particles", "2000", "--summary",
                       str(summ), "--table", str(table), "--plot", str(plot),
                       "--output", str(tmp / "vtu"), "--no-warmup", "-ksp_rtol", "1e-10"],
                   timeout=120)
    return proc, json.loads(summ.read_text()), table, plot, tmp


@pytest.mark.mpi
def test_every_stage_is_timed(small_bench):
    _, results, _, _, _ = small_bench
    assert isinstance(results, list) and len(results) == 1
    e = results[0]
    assert e["ranks"] == 2 and e["interior_particles"] == 2000
    for key in ("ranks", "interior_particles", "times", "presolve_s", "ksp_s", "baseline_ksp_s",
                "iterations", "peak_rss_mb", "total_s", "ratios", "baseline"):
        assert key in e, key
    assert list(e["times"]) == list(bench.STAGES)
    for stage in bench.STAGES:  # on 2 ranks every stage does work
        assert e["times"][stage] > 0.0, stage
    # no relation between the times is asserted: they are wall-clock maxima over ranks
    assert e["iterations"] > 0 and e["converged_reason"].startswith("CONVERGED")
    # the default lsq4p at N = 2000: 1.9e-5 measured at 936e03d (4.2e-5 at fb10e71, with 30
    # neighbours); about 3x each way
    assert 6e-6 < e["delta"] < 6e-5


@pytest.mark.mpi
def test_summary_agrees_with_the_solution_it_wrote(small_bench):
    """Independent of the bench's own arithmetic: δ and the counts recomputed from the
    .pvtu that the output stage wrote (read back with read_solution)."""
    _, results, _, _, tmp = small_bench
    e = results[0]
    (main,) = (tmp / "vtu").rglob("*.pvtu")
    pts, data = read_solution(main)
    inner = data["boundary"] == 0
    assert int(inner.sum()) == e["interior_particles"] == 2000
    assert sorted(set(data["rank"].tolist())) == [0, 1]
    assert len(np.unique(data["id"])) == len(pts)
    u, ex = data["u"][inner], data["u_exact"][inner]
    assert e["delta"] == pytest.approx(np.abs(u - ex).max() / np.abs(ex).max(), rel=1e-12)
    assert len(e["peak_rss_mb"]) == 2 and all(v > 0 for v in e["peak_rss_mb"])


@pytest.mark.mpi
def test_baseline_is_pinned_and_best_of_three(small_bench):
    e = small_bench[1][0]
    b = e["baseline"]
    assert b["iterations"] > 0 and abs(b["unknowns"] - 2000) <= 100
    assert len(b["ksp_runs_s"]) == 3 and e["baseline_ksp_s"] == pytest.approx(min(b["ksp_runs_s"]))
    # the baseline keeps PETSc's BoomerAMG defaults and its rtol whatever the command line
    # says; the method's solve takes the command line's options
    assert b["solver_options"]["pc_hypre_boomeramg_coarsen_type"] == "Falgout"
    assert b["solver_options"]["ksp_rtol"] == "1e-12"
    assert e["solver_options"]["ksp_rtol"] == "1e-10"
    assert e["solver_options"]["pc_hypre_boomeramg_coarsen_type"] == "HMIS"
    assert 1e-10 * 0.01 < e["relative_residual"] <= 1e-10
    # the method's KSP is the best of as many fresh KSPs as the baseline's
    assert len(e["ksp_runs_s"]) == 3 and e["ksp_s"] == pytest.approx(min(e["ksp_runs_s"]))
    cpu = e["cpu_times"]["pc setup"] + e["cpu_times"]["solve"]
    assert cpu == pytest.approx(min(e["ksp_cpu_runs_s"]))
    assert len(b["ksp_cpu_runs_s"]) == 3
    assert b["cpu_ksp_s"] == pytest.approx(min(b["ksp_cpu_runs_s"]))
    # 2,000 unknowns stay PETSc AIJ (below HYPRE_MATRIX_FROM): no conversion to count
    assert e["conversion_s"] == 0.0 and b["conversion_s"] == 0.0


class _Clock:
    """Stage times that a fake solve advances (what best_ksp reads of a Stages)."""

    def __init__(self):
        self.times: dict = {}
        self.cpu: dict = {}

    def add(self, stage, wall, cpu):
        self.times[stage] = self.times.get(stage, 0.0) + wall
        self.cpu[stage] = self.cpu.get(stage, 0.0) + cpu

    from sphpetsc.petsc.solver import Stages

    local_increments = Stages.local_increments


def test_best_ksp_counts_the_conversion_in_every_repeat():
    """Only the first solve converts A to hypre (0.5 s wall, 0.4 s CPU, inside its PC
    setup): every repeat is charged it, so a repeat cannot win by skipping it."""
    from mpi4py import MPI

    from sphpetsc.petsc import solver

    clock = _Clock()
    setups, solves = [1.5, 1.0, 1.1], [2.0, 1.5, 1.2]

    def solve(i):
        if i == 0:
            solver.CONVERSION_TIMES[:] = [(0.5, 0.4)]
        clock.add("pc setup", setups[i], setups[i] - 0.1)
        clock.add("solve", solves[i], solves[i])
        return f"solution {i}"

    got = measure.best_ksp(MPI.COMM_SELF, clock, solve, 3)
    assert got["solution"] == "solution 2"
    assert got["runs"] == pytest.approx([3.5, 3.0, 2.8])
    assert got["times"] == pytest.approx({"pc setup": 1.6, "solve": 1.2})
    assert got["cpu_runs"] == pytest.approx([3.4, 2.8, 2.6])
    assert got["conversion_s"] == 0.5 and got["conversion_cpu_s"] == 0.4
    # one solve: its own times as they are (the conversion is already in them)
    clock2 = _Clock()

    def once(i):
        solver.CONVERSION_TIMES[:] = [(0.5, 0.4)]
        clock2.add("pc setup", 1.5, 1.4)
        clock2.add("solve", 2.0, 2.0)

    one = measure.best_ksp(MPI.COMM_SELF, clock2, once, 1)
    assert one["runs"] == pytest.approx([3.5]) and one["repeats_s"] == 0.0


@pytest.mark.mpi
def test_stages_and_ratios_are_printed(small_bench):
    proc, _, _, _, tmp = small_bench
    out = proc.stdout
    assert "/ FD5" in out and "baseline FD5" in out
    for stage in (*bench.STAGES, "pre-solve", "KSP (setup+solve)", "total"):
        assert f"  {stage} " in out, stage
    # the output stage wrote the files it timed, where --output said
    assert list((tmp / "vtu").rglob("*.pvtu"))


@pytest.mark.mpi
def test_markdown_and_plot(small_bench):
    _, results, table, plot, _ = small_bench
    text = table.read_text()
    for head in ("Stage times", "Ratio to the baseline", "Cost per particle", "memory"):
        assert head in text
    assert "| 2 | 2,000 |" in text
    assert "### Targets" not in text and "missed" not in text  # verdicts are not ours
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not list(plot.parent.glob(".*tmp*"))  # the atomic writer left nothing behind
    # merging is idempotent and keeps one entry per (ranks, N, scheme)
    merged, tta = bench.merge_results([results, results])
    assert len(merged) == 1 and tta is None


def _entry(ranks: int, n: int, scheme: str = "lsq", **over) -> dict:
    times = {s: 1e-6 * n / ranks for s in bench.STAGES}
    e = {"ranks": ranks, "interior_particles": n, "scheme": scheme, "times": times,
         "presolve_s": 6e-6 * n / ranks, "ksp_s": 2e-6 * n / ranks, "total_s": 9e-6 * n / ranks,
         "us_per_particle": {s: 1e6 * t / n for s, t in times.items()}, "iterations": 15,
         "converged_reason": "CONVERGED_RTOL", "peak_rss_sum_mb": 1000.0,
         "baseline_ksp_s": 1e-6 * n / ranks}
    e.update(over)
    return e


def test_merge_keeps_the_later_entry_and_every_tta():
    a, b = _entry(2, 1000, iterations=10), _entry(2, 1000, iterations=11)
    t1 = {"time_to_accuracy": {}, "target_delta": 1e-4}
    t2 = {"time_to_accuracy": {}, "target_delta": 1e-6}
    entries, ttas = report.split_results([[a, _entry(1, 5000)], t1, [b], t2])
    assert [(e["ranks"], e["interior_particles"]) for e in entries] == [(1, 5000), (2, 1000)]
    assert entries[1]["iterations"] == 11 and ttas == [t1, t2]
    assert bench.merge_results([t1, t2])[1] is t2
    with pytest.raises(ValueError, match="lacks 'ranks'"):
        report.split_results([[{"interior_particles": 3}]])


def test_targets_script(tmp_path):
    fd5 = {"reached": True, "seconds": 2.0}
    results = [_entry(2, 10**6, total_s=10.0, presolve_s=1.0, ksp_s=4.0, baseline_ksp_s=1.0),
               _entry(1, 10**6, total_s=19.0), _entry(2, 10**4),
               _entry(2, 10**6, "lsq4", total_s=25.0, iterations=40),
               _entry(2, 10**4, "lsq4", iterations=20)]
    tta = {"time_to_accuracy": {"lsq": {"reached": True, "seconds": 3.0}, "fd5": fd5,
                                "robust": {"reached": False, "seconds": None}},
           "target_delta": 1e-4, "solution": "u3", "ranks": 2}
    (tmp_path / "b.json").write_text(json.dumps(results))
    (tmp_path / "t.json").write_text(json.dumps(tta))
    proc = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "targets.py"),
                           str(tmp_path / "b.json"), str(tmp_path / "t.json")],
                          capture_output=True, text=True, timeout=60, check=True)
    rows = {ln.split(" | ")[0].lstrip("| "): ln for ln in proc.stdout.splitlines()
            if ln.startswith("| ") and " | " in ln}

    def verdict(prefix: str) -> str:
        (row,) = [v for k, v in rows.items() if k.startswith(prefix)]
        return row.rstrip(" |").rsplit(" | ", 1)[1]

    assert verdict("lsq at 10^6: pre-solve") == "met"  # 1.0 ≤ 0.5 × 4.0
    assert verdict("lsq at 10^6: KSP") == "**missed**"  # 4 × the baseline
    assert verdict("2 ranks") == "met"  # 19 / 10 = 1.9
    assert verdict("lsq4 at 10^6: total") == "**missed**"  # 25 > 2 × 10
    assert verdict("lsq4: iterations") == "**missed**"  # 20–40
    assert verdict("time to δ ≤ 0.0001") == "met"  # 3 / 2 = 1.5 ≤ 2
    assert verdict("time to δ ≤ 1e-06") == "–"  # not measured


@pytest.mark.mpi
def test_time_to_accuracy(tmp_path):
    summ = tmp_path / "tta.json"
    target = 1e-2
    proc = run_mpi(2, ["-m", "sphpetsc", "bench", "--time-to-accuracy", "--target-delta",
                       str(target), "--start", "1000", "--repeat", "0", "--max-particles",
                       "4000", "--schemes", "robust,lsq,fd5", "--no-warmup",
                       "--summary", str(summ)], timeout=120)
    tta = json.loads(summ.read_text())["time_to_accuracy"]
    assert list(tta) == ["robust", "lsq", "fd5"]
    for name in ("lsq", "fd5"):
        r = tta[name]
        assert r["reached"] and r["delta"] <= target, name
        assert r["seconds"] > 0 and r["particles"] > 0
        below, d_below = r["fails_below"]
        assert d_below > target and below < r["particles"] <= 1.15 * below + 1e-9, name
        assert name in proc.stdout
    # the linear rule stops converging when h shrinks with dx: δ ≈ 0.2 at any N
    assert not tta["robust"]["reached"] and tta["robust"]["delta"] > 0.1
    assert "not reached by N_max = 4,000" in tta["robust"]["note"]
    assert tta["fd5"]["layout"] == "grid" and tta["lsq"]["layout"] == "halton"
    assert "/ fd5" in proc.stdout


@pytest.mark.mpi
def test_amg_tuning_runs(tmp_path):
    summ = tmp_path / "amg.json"
    proc = run_mpi(2, ["-m", "sphpetsc", "bench", "--amg-tuning", "--particles", "1000",
                       "--amg-sets", "default", "hmis-ext+i", "--repeat", "0", "--summary",
                       str(summ)], timeout=120)
    rows = json.loads(summ.read_text())["amg_tuning"]
    assert [r["set"] for r in rows] == ["default", "hmis-ext+i"]
    for r in rows:
        assert r["iterations"] > 0 and r["converged_reason"].startswith("CONVERGED")
        assert r["complexity"]["operator"] >= 1.0 and r["complexity"]["levels"] >= 2
    # one matrix, two preconditioners: the same discrete solution to the solver's tolerance
    assert rows[0]["delta"] == pytest.approx(rows[1]["delta"], rel=1e-6)
    # HMIS coarsens harder than Falgout: fewer levels' worth of operator
    assert rows[1]["complexity"]["operator"] < rows[0]["complexity"]["operator"]
    assert "| option set |" in proc.stdout


def test_amg_sweep_leaves_the_conversion_out(monkeypatch):
    """The sweep's first solve hands A to hypre for every set after it: that conversion
    (made 0.5 s slower here) is not charged to the set that happens to run first."""
    from mpi4py import MPI

    from sphpetsc import get_method
    from sphpetsc.petsc import solver

    real = solver.hypre_operator

    def slow(ksp, A):
        t0 = time.perf_counter()
        done = real(ksp, A)
        if done:
            time.sleep(0.5)
            solver.CONVERSION_TIMES[:] = [(time.perf_counter() - t0, 0.0)]
        return done

    monkeypatch.setattr(solver, "HYPRE_MATRIX_FROM", 100)
    monkeypatch.setattr(solver, "hypre_operator", slow)
    rows = amg.amg_sweep(MPI.COMM_SELF, get_method("lsq"), [400],
                         ["hypre-defaults", "hd-st0.5"])
    assert [r["iterations"] > 0 for r in rows] == [True, True]
    assert all(r["pc_setup_s"] < 0.4 and r["cpu_s"] < 0.4 for r in rows), rows


def test_amg_options_and_statistics():
    assert amg.amg_options("default") == amg.AMG_DEFAULTS
    o = amg.amg_options("hmis-ext+i", {"ksp_monitor": None})
    assert o["pc_hypre_boomeramg_coarsen_type"] == "HMIS" and "ksp_monitor" in o
    assert o["pc_hypre_boomeramg_relax_type_down"] == "symmetric-SOR/Jacobi"
    with pytest.raises(ValueError, match="AMG set"):
        amg.amg_options("nope")
    text = " Num levels = 6\n  grid = 1.50\n operator = 2.25\n memory = 2.50\n"
    assert amg.parse_statistics(text) == {"levels": 6, "grid": 1.5, "operator": 2.25,
                                          "memory": 2.5}


def test_baseline_options_pin_amg_only():
    o = measure.baseline_options({"-sphpetsc_ksp_monitor": None, "ksp_rtol": "1e-6",
                                  "pc_hypre_boomeramg_strong_threshold": "0.9"})
    assert "ksp_monitor" in o and o["ksp_rtol"] == measure.BASELINE_OPTIONS["ksp_rtol"]
    assert o["pc_hypre_boomeramg_strong_threshold"] == "0.25"


@pytest.mark.parametrize("args,needle", [
    (["--particles", "0"], "--particles"),
    (["--time-to-accuracy", "--amg-tuning"], "exclude"),
    (["--amg-sets", "nope", "--amg-tuning"], "--amg-sets"),
    (["--time-to-accuracy", "--schemes", "lsq,nope"], "nope"),
])
def test_bad_bench_input(capsys, args, needle):
    from sphpetsc.cli import main as cli

    assert cli.main(["bench", *args]) == 2  # a usage error, before any solve
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith("sphpetsc: error:") and needle in err[0], err


@pytest.mark.mpi
def test_bad_merge_input_fails_on_every_rank(tmp_path):
    # the files are read on rank 0 only: the other rank must fail with it, not hang
    proc = run_mpi(2, ["-m", "sphpetsc", "bench", "--merge", "missing.json"], timeout=60,
                   check=False, cwd=tmp_path)
    assert proc.returncode == 1
    mine = [ln for ln in proc.stderr.splitlines() if ln.startswith("sphpetsc: error:")]
    assert len(mine) == 1 and "missing.json" in mine[0], proc.stderr
    assert "Traceback" not in proc.stderr


def _fake_run(c: float, count_of=int, order: float = 1.0, floor: float = 0.0):
    calls = []

    def run(n):
        m = count_of(n)
        calls.append(m)
        # δ ∝ N^-order with a wobble, as on Halton particles, and an optional plateau
        d = c / m**order * (1.0 + 0.05 * math.sin(m)) + floor
        return {"interior_particles": m, "delta": d, "seconds": 1e-3, "scheme": "fake"}

    return run, calls


@pytest.mark.parametrize("layout", ["halton", "grid"])
@pytest.mark.parametrize("start", [1000, 10_000, 300_000])
def test_search_brackets_within_a_step(layout, start):
    count_of = bench.grid_count if layout == "grid" else int
    run, calls = _fake_run(3.5, count_of)
    res = bench.search_count(run, start, 1e-4, count_of=count_of)
    n, below = res["particles"], res["below"]
    assert res["delta"] <= 1e-4
    assert below is not None and below[1] > 1e-4
    assert below[0] < n <= 1.15 * below[0]
    assert len(calls) <= 12, calls  # the order-based jump gets close at once


def test_search_gives_up_on_a_plateau():
    run, calls = _fake_run(3.5, floor=2e-4)  # never below 2e-4
    with pytest.raises(accuracy.NotReached) as exc:
        bench.search_count(run, 1000, 1e-4, max_n=4_000_000)
    assert exc.value.delta > 2e-4 and exc.value.particles == max(calls)
    assert len(calls) <= 4 and max(calls) < 4_000_000  # stopped on the measured order


def test_search_not_reached_at_max():
    run, calls = _fake_run(3.5)  # needs 35,000
    with pytest.raises(accuracy.NotReached, match="by 20,000"):
        bench.search_count(run, 1000, 1e-4, max_n=20_000)
    assert max(calls) <= 20_000


def test_bench_leaves_no_options_behind(capsys, tmp_path):
    from petsc4py import PETSc

    from sphpetsc.cli import main as cli

    before = PETSc.Options().getAll()
    assert cli.main(["bench", "--particles", "500", "--no-output", "--no-warmup",
                     "--baseline-repeat", "1", "--summary", str(tmp_path / "b.json")]) == 0
    assert PETSc.Options().getAll() == before
    e = json.loads((tmp_path / "b.json").read_text())[0]
    assert e["ranks"] == 1 and e["iterations"] > 0 and e["baseline"]["iterations"] > 0
    assert "baseline FD5" in capsys.readouterr().out


# --------------------------------------------------------------------------------------------
# the AMG sweep's section writer, the preconditioning matrix, the peer


@pytest.mark.mpi
def test_amg_sweep_with_pmat_writes_its_section(tmp_path):
    doc = tmp_path / "amg.md"
    doc.write_text("# AMG\n\nkept text\n")
    args = ["-m", "sphpetsc", "bench", "--amg-tuning", "--scheme", "lsq4", "--particles",
            "1200", "--amg-sets", "hypre-defaults", "hd-st0.5-sw2", "--repeat", "0",
            "--amg-doc", str(doc), "--amg-key", "t"]
    run_mpi(2, [*args, "--summary", str(tmp_path / "a.json")], timeout=180)
    run_mpi(2, [*args, "--amg-pmat", "lsq", "--summary", str(tmp_path / "p.json")],
            timeout=180)
    a = json.loads((tmp_path / "a.json").read_text())["amg_tuning"]
    p = json.loads((tmp_path / "p.json").read_text())["amg_tuning"]
    assert [r["pmat"] for r in a + p] == ["A", "A", "lsq", "lsq"]
    # more sweeps per level and a higher threshold: fewer iterations on the lsq4 matrix
    assert a[1]["iterations"] < a[0]["iterations"]
    # the preconditioner changes, the matrix does not: the same solution
    assert p[0]["delta"] == pytest.approx(a[0]["delta"], rel=1e-6)
    assert a[0]["nnz_per_row"] > p[0]["nnz_per_row"] or a[0]["nnz_per_row"] > 40
    text = doc.read_text()
    # the second run replaced the first one's section (same key), the rest is kept
    assert text.startswith("# AMG\n\nkept text\n") and text.count("<!-- amg:t -->") == 1
    assert "--amg-pmat lsq" in text and "| lsq4 | lsq | " in text


def test_amg_pivot_and_section_replace(tmp_path):
    rows = [{"set": s, "scheme": "lsq4", "pmat": "A", "interior_particles": n,
             "nnz_per_row": 71.0, "iterations": its, "ksp_s": 1.0, "cpu_s": 0.5,
             "pc_setup_s": 0.4, "solve_s": 0.6, "ranks": 2, "error": None,
             "converged_reason": "CONVERGED_RTOL", "complexity": {}}
            for s, n, its in (("a", 100, 29), ("b", 100, 21), ("a", 400, 35))]
    table = amg.format_amg_pivot(rows).splitlines()
    assert table[0] == "| matrix | P | N | nnz/row | `a` | `b` |"
    assert table[2].startswith("| lsq4 | A | 100 | 71 | 29 its, 1.00 s")
    assert table[3].endswith("|  |")  # set b not run at N = 400
    f = tmp_path / "x.md"
    amg.write_amg_section(f, "k", "one")
    amg.write_amg_section(f, "j", "two")
    amg.write_amg_section(f, "k", "three")
    text = f.read_text()
    assert "one" not in text and text.index("three") < text.index("two")


def test_peer_rows_solve_a_quadratic_exactly():
    # the 5-point Laplacian as 'peer weights' on a lattice: exact for a quadratic, so the
    # assembly of the rows, the boundary values and the SuperLU solve are checked
    from sphpetsc import Problem, UnitSquare, from_arrays
    from sphpetsc.studies.bench import peer

    m = 12
    x = np.linspace(0.0, 1.0, m + 2)
    X, Y = np.meshgrid(x, x)
    ring = (X == 0) | (X == 1) | (Y == 0) | (Y == 1)
    pts = np.column_stack([X.ravel(), Y.ravel()])
    parts = from_arrays(UnitSquare(), pts[~ring.ravel()], pts[ring.ravel()])
    prob = Problem.from_solution(lambda x, y: x**2 + 3 * y**2 + x * y,
                                 lambda x, y: np.full_like(x, 8.0))
    rows = np.flatnonzero(~parts.boundary)
    nb, win = peer.gmls_neighbours(parts.points, parts.points[rows], 5)
    assert (nb[:, 0] == rows).all() and np.allclose(win, peer.WINDOW_FACTOR * x[1])
    h2 = x[1] ** 2
    w = np.tile([-4.0 / h2] + [1.0 / h2] * 4, (len(rows), 1))
    u, _ = peer.solve_rows(parts, prob, rows, nb, w)
    exact = prob.exact_values(parts.points[rows])
    assert np.abs(u - exact).max() < 1e-12 * np.abs(exact).max()
    assert [peer.monomials(d) for d in peer.PEER_DEGREES] == [10, 21, 28]
    with pytest.raises(ValueError, match="only 196 particles"):
        peer.gmls_neighbours(parts.points, parts.points[rows], 197)


def test_peer_report_and_missing_python(capsys, tmp_path):
    from sphpetsc.cli import main as cli
    from sphpetsc.studies.bench import peer

    rows = [{"n": 100, "solution": "u3", "method": "lsq", "delta": 3e-4,
             "interior_particles": 100},
            {"n": 100, "solution": "u3", "method": "gmls3", "delta": 1.6e-3,
             "interior_particles": 100, "degree": 3, "neighbours": 20, "us_per_node": 12.5,
             "weights_s": 0.00125, "solve_s": 0.01, "version": "1.7.6"}]
    text = peer.peer_report(rows, "cmd", "0.1")
    assert "| u3 | 100 | 3.00e-04 | 1.60e-03 |" in text and "| 12.5 |" in text
    assert "pycompadre 1.7.6" in text
    missing = str(tmp_path / "nope" / "python")
    assert cli.main(["bench", "--peer", "--peer-python", missing]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and "scripts/setup --peers" in err[0] and missing in err[0], err


@pytest.mark.skipif(not (ROOT / ".venv-peers" / "bin" / "python").exists(),
                    reason="the peer environment (scripts/setup --peers) is not installed")
def test_peer_gmls_converges():
    from sphpetsc import UnitSquare, generate, get_problem
    from sphpetsc.studies.bench import peer

    prob = get_problem("u3")
    py = peer.peer_python()
    d = [peer.solve_gmls(generate(UnitSquare(), n, "halton", 0), prob, 3, py)["delta"]
         for n in (1000, 4000)]
    assert d[1] < d[0] / 3  # second order or better: halving the spacing gains ≥ 3x


def test_default_targets_of_issue_17(tmp_path):
    """The default's targets: CPU ratios where recorded (the wall ratio beside), the 4·10^6
    memory, and a 3D entry of the same scheme and N not mistaken for the square's."""
    cpu = {s: 0.0 for s in bench.STAGES}
    cpu.update({"stencil": 20.0, "pc setup": 2.0, "solve": 5.0})  # KSP 7 s, total 27 s
    e1 = _entry(2, 10**6, "lsq4p", iterations=26, delta=3e-11, cpu_times=cpu,
                cpu_ratios={"ksp": 3.5, "total": 13.5},
                ratios={"ksp": 5.0, "total": 20.0}, baseline={"cpu_ksp_s": 2.0})
    e4 = _entry(2, 4 * 10**6, "lsq4p", iterations=36, delta=8e-12, peak_rss_sum_mb=4000.0,
                peak_rss_mb=[2000.0, 2000.0])
    e3d = _entry(2, 10**6, "lsq4p", iterations=99, delta=1e-3, domain="Box(x0=0.0)")
    (tmp_path / "b.json").write_text(json.dumps([e1, e4, e3d]))
    proc = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "targets.py"),
                           str(tmp_path / "b.json")],
                          capture_output=True, text=True, timeout=60, check=True)
    rows = {ln.split(" | ")[0].lstrip("| "): ln for ln in proc.stdout.splitlines()
            if ln.startswith("| lsq4p")}

    def verdict(prefix: str) -> str:
        (row,) = [v for k, v in rows.items() if k.startswith(prefix)]
        return row.rstrip(" |").rsplit(" | ", 1)[1]

    assert verdict("lsq4p at 10^6: iterations") == "met"  # 26 (the 3D entry's 99 ignored)
    assert verdict("lsq4p at 4·10^6: iterations") == "**missed**"  # 36 > 35
    assert verdict("lsq4p at 10^6: KSP") == "met"  # CPU 3.5 ≤ 4, though wall 5.0
    assert "CPU 7.0 s / 2.00 s = 3.50× (wall 5.00×)" in rows["lsq4p at 10^6: KSP ≤ 4× the "
                                                              "5-point Laplacian's KSP"]
    assert verdict("lsq4p at 10^6: total ≤ 8×") == "**missed**"  # 13.5 > 8
    assert verdict("lsq4p at 4·10^6: peak RSS") == "met"  # 3.9 GB ≤ 4.5
    # 1e6 · (search + stencil CPU) · ranks / N = 1e6 · 20 · 2 / 1e6 = 40 µs > 30
    assert verdict("lsq4p at 10^6: stencil") == "**missed**"
    # each missed target of the default says what stands in its way
    notes = proc.stdout.split("#### The missed targets")[1].split("### Targets (issue 11)")[0]
    assert "one compiled pass" in notes and "lsq4p at 10^6: total ≤ 8×" in notes
    total = notes.split("lsq4p at 10^6: total ≤ 8×")[1].split("\n- **")[0]
    assert "The stencil is most of it" in total  # the total's own obstacle, not the KSP's
    # stencil at 30 µs (15 s per rank) + KSP at 4 × 2 s + other stages 0 s = 23 s = 11.5×
    assert "the total would be 11.5× FD5's KSP" in total and "cannot be met" in total
    # 8 × 2 s − 8 s = 8 s of stencil = 16 µs per particle per rank
    assert "at most 16 µs" in total


def test_default_targets_with_repeated_runs(tmp_path):
    """Other runs of the default at 10^6 (``--repeats``, each file read alone) put their own
    ratios beside the run's: a KSP met in one run and missed in the other is said so, and
    its note says what stands in the way."""
    cpu = {s: 0.0 for s in bench.STAGES}
    cpu.update({"stencil": 10.0, "pc setup": 2.0, "solve": 5.0})
    runs = [_entry(2, 10**6, "lsq4p", iterations=25, delta=3e-11, cpu_times=cpu,
                   cpu_ratios={"ksp": ksp, "total": 3 * ksp},
                   ratios={"ksp": ksp, "total": 3 * ksp}, baseline={"cpu_ksp_s": 7.0 / ksp})
            for ksp in (3.5, 4.5, 4.6)]
    files = []
    for i, e in enumerate(runs):
        files.append(tmp_path / f"r{i}.json")
        files[-1].write_text(json.dumps([e]))
    proc = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "targets.py"),
                           str(files[0]), "--repeats", str(files[1]), str(files[2])],
                          capture_output=True, text=True, timeout=60, check=True)
    (ksp,) = [ln for ln in proc.stdout.splitlines() if ln.startswith("| lsq4p at 10^6: KSP ≤")]
    assert "3 runs: 3.50×, 4.50×, 4.60×" in ksp and ksp.endswith("| met in 1 of 3 runs |")
    (total,) = [ln for ln in proc.stdout.splitlines()
                if ln.startswith("| lsq4p at 10^6: total ≤ 8×")]
    assert total.endswith("| **missed** |")  # 10.5, 13.5, 13.8 > 8
    assert "- **lsq4p at 10^6: KSP ≤ 4×" in proc.stdout.split("#### The missed targets")[1]
