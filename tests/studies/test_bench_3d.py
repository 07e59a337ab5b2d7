"""``sphpetsc bench --domain`` in 3D: the stages, memory and ratios of a 3D solve against
FD7 on the unit cube's grid, solved in the same run (small N), and the memory of each
stage that the bench records in 2D and 3D alike."""

from __future__ import annotations

import json

import pytest
from conftest import run_mpi

from sphpetsc.studies import bench
from sphpetsc.studies.bench.fd7 import fd7_grid_size


def _bench(tmp_path, *args):
    summ = tmp_path / "bench.json"
    proc = run_mpi(2, ["-m", "sphpetsc", "bench", *args, "--summary", str(summ),
                       "--no-output", "--no-warmup", "--baseline-repeat", "1"], timeout=240)
    return proc, json.loads(summ.read_text())


@pytest.mark.mpi
def test_box_bench_against_fd7(tmp_path):
    # u1 = x + y + z: both the 3D default and FD7 (exact for quadratics) give it to rounding
    proc, (e,) = _bench(tmp_path, "--domain", "box:0,0,0,1,1,1", "--particles", "3000",
                        "--solution", "u1")
    assert e["dim"] == 3 and e["domain"].startswith("Box(")
    assert e["interior_particles"] == 3000 and e["ranks"] == 2
    assert e["converged_reason"].startswith("CONVERGED") and e["delta"] < 1e-9
    b = e["baseline"]
    assert b["method"] == "fd7" and b["unknowns"] == fd7_grid_size(3000) ** 3 == 2744
    assert b["delta"] < 1e-10 and b["iterations"] > 0
    assert b["nonzeros"] == 7 * 14**3 - 6 * 14**2  # the 7-point star, cut at the faces
    # 3D rows are wider than 2D's: the default's 3D stencil (tens of nonzeros per row)
    assert 30 < e["nonzeros_per_row"] < 150
    for stage in bench.STAGES[:-1]:  # every stage but the output (--no-output) is timed
        assert e["times"][stage] > 0.0 and e["cpu_times"][stage] >= 0.0, stage
    assert e["ratios"]["ksp"] > 0 and e["cpu_ratios"]["ksp"] > 0
    assert "/ FD7" in proc.stdout and "baseline FD7" in proc.stdout


@pytest.mark.mpi
def test_ball_bench_and_stage_memory(tmp_path):
    _, (e,) = _bench(tmp_path, "--domain", "ball:0,0,0,1", "--particles", "2000",
                     "--solution", "u4")
    assert e["dim"] == 3 and e["domain"].startswith("Ball(")
    assert e["converged_reason"].startswith("CONVERGED") and e["delta"] < 1e-2
    peak, after = e["stage_peak_rss_mb"], e["rss_after_stage_mb"]
    assert set(peak) == set(after) >= {"particles", "stencil", "assembly", "pc setup", "solve"}
    for stage in peak:  # per rank: a stage's peak is at least what it left behind
        assert all(p >= a > 0 for p, a in zip(peak[stage], after[stage])), stage
    # the run's peak is the largest of the stage peaks and the gaps between stages
    gaps = e["gap_peak_rss_mb"]
    for r in range(2):
        top = max(max(v[r] for v in peak.values()), max(v[r] for v in gaps.values()))
        assert e["peak_rss_mb"][r] >= top - 1.0


def test_bad_domain_is_one_line(capsys):
    from sphpetsc.cli import main as cli

    assert cli.main(["bench", "--domain", "ball:0,0,1"]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and "--domain" in err[0] and "ball" in err[0], err
    assert cli.main(["bench", "--domain", "box:0,0,0,1,1,1", "--amg-tuning"]) == 2
    assert "--domain is for the bench mode" in capsys.readouterr().err
