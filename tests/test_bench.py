"""``sphpetsc bench``: it completes and reports every stage (no timed assertions)."""

from __future__ import annotations

import json
import math

import pytest
from conftest import run_mpi

from sphpetsc.studies import bench

pytestmark = pytest.mark.mpi


@pytest.fixture(scope="module")
def small_bench(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("bench")
    summ, table, plot = tmp / "bench.json", tmp / "bench.md", tmp / "stages.png"
    proc = run_mpi(2, ["-m", "sphpetsc", "bench", "--particles", "2000", "--summary",
                       str(summ), "--table", str(table), "--plot", str(plot),
                       "--output", str(tmp / "vtu")], timeout=120)
    return proc, json.loads(summ.read_text()), table, plot, tmp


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
        assert e["ratios"][stage] == pytest.approx(e["times"][stage] / e["baseline_ksp_s"])
    assert e["presolve_s"] == pytest.approx(sum(e["times"][s] for s in bench.PRESOLVE_STAGES))
    assert e["ksp_s"] == pytest.approx(e["times"]["pc setup"] + e["times"]["solve"])
    assert e["total_s"] >= e["presolve_s"] + e["ksp_s"]
    assert e["baseline_ksp_s"] > 0.0 and e["baseline"]["iterations"] > 0
    assert abs(e["baseline"]["unknowns"] - 2000) <= 100
    assert e["baseline"]["solver_options"]["pc_hypre_boomeramg_coarsen_type"] == "Falgout"
    assert e["iterations"] > 0 and e["converged_reason"].startswith("CONVERGED")
    assert len(e["peak_rss_mb"]) == 2 and all(v > 0 for v in e["peak_rss_mb"])


def test_stages_and_ratios_are_printed(small_bench):
    proc, _, _, _, tmp = small_bench
    out = proc.stdout
    assert "/ FD5 KSP" in out and "baseline FD5" in out
    for stage in (*bench.STAGES, "pre-solve", "KSP (setup+solve)", "total"):
        assert f"  {stage} " in out, stage
    # the output stage wrote the files it timed, where --output said
    assert list((tmp / "vtu").rglob("*.pvtu"))


def test_markdown_and_plot(small_bench):
    _, results, table, plot, _ = small_bench
    text = table.read_text()
    for head in ("Stage times", "Ratio to the baseline", "Cost per particle", "memory",
                 "Targets"):
        assert head in text
    assert "| 2 | 2,000 |" in text
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # merging is idempotent and keeps one entry per (ranks, N)
    merged, tta = bench.merge_results([results, results])
    assert len(merged) == 1 and tta is None


def test_time_to_accuracy(tmp_path):
    summ = tmp_path / "tta.json"
    target = 1e-2
    proc = run_mpi(2, ["-m", "sphpetsc", "bench", "--time-to-accuracy", "--target-delta",
                       str(target), "--start", "1000", "--repeat", "0", "--summary", str(summ)],
                   timeout=120)
    tta = json.loads(summ.read_text())["time_to_accuracy"]
    assert set(tta) == {"lsq", "p1fem", "fd5"}
    for name, r in tta.items():
        assert r["delta"] <= target, name
        assert r["seconds"] > 0 and r["particles"] > 0
        below, d_below = r["fails_below"]
        assert d_below > target and below < r["particles"] <= 1.15 * below + 1e-9, name
        assert name in proc.stdout
    assert tta["fd5"]["layout"] == "grid" and tta["lsq"]["layout"] == "halton"
    assert "lsq / p1fem time" in proc.stdout


def test_amg_tuning_runs(tmp_path):
    summ = tmp_path / "amg.json"
    proc = run_mpi(2, ["-m", "sphpetsc", "bench", "--amg-tuning", "--particles", "1500",
                       "--amg-sets", "default", "hmis-ext+i", "--repeat", "0", "--summary",
                       str(summ)], timeout=120)
    rows = json.loads(summ.read_text())["amg_tuning"]
    assert [r["set"] for r in rows] == ["default", "hmis-ext+i"]
    for r in rows:
        assert r["iterations"] > 0 and r["converged_reason"].startswith("CONVERGED")
        assert r["complexity"]["operator"] >= 1.0 and r["complexity"]["levels"] >= 2
    assert "| option set |" in proc.stdout


@pytest.mark.parametrize("args,needle", [
    (["--particles", "0"], "--particles"),
    (["--time-to-accuracy", "--amg-tuning"], "exclude"),
    (["--amg-sets", "nope", "--amg-tuning"], "--amg-sets"),
    (["--merge", "missing.json"], "missing.json"),
])
def test_bad_bench_input(tmp_path, args, needle):
    proc = run_mpi(2, ["-m", "sphpetsc", "bench", *args], timeout=60, check=False,
                   cwd=tmp_path)
    assert proc.returncode != 0
    mine = [ln for ln in proc.stderr.splitlines() if ln.startswith("sphpetsc: error:")]
    assert len(mine) == 1 and needle in mine[0], proc.stderr
    assert "Traceback" not in proc.stderr


def _fake_run(c: float, count_of=int):
    calls = []

    def run(n):
        m = count_of(n)
        calls.append(m)
        # second order with a wobble, as on Halton particles
        d = c / m * (1.0 + 0.05 * math.sin(m))
        return {"interior_particles": m, "delta": d, "seconds": 1e-3, "scheme": "fake"}

    return run, calls


@pytest.mark.parametrize("layout", ["halton", "grid"])
@pytest.mark.parametrize("start", [1000, 10_000, 300_000])
def test_search_brackets_within_a_step(layout, start):
    count_of = bench._grid_count if layout == "grid" else int
    run, calls = _fake_run(3.5, count_of)
    res = bench.search_count(run, start, 1e-4, count_of=count_of)
    n, below = res["particles"], res["below"]
    assert res["delta"] <= 1e-4
    assert below is not None and below[1] > 1e-4
    assert below[0] < n <= 1.15 * below[0]
    assert len(calls) <= 12, calls  # the order-based jump gets close at once
