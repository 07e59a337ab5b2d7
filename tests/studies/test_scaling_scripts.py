"""The weak-scaling and preconditioning-matrix benchmarks, run end to end at tiny N.

Each runs as a command (``python benchmarks/NAME.py ...``: benchmarks are scripts, not
modules to import), starts its ``mpiexec`` job(s) and writes its page and JSON to a
temporary folder; the checks are on counts and errors, never on times.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest
from conftest import ROOT
from mpi4py import MPI

import sphpetsc


def run_benchmark(name: str, *args: str, timeout: float = 900) -> None:
    """``python benchmarks/NAME.py ARGS``; fails the test unless it exits 0."""
    proc = subprocess.run([sys.executable, str(ROOT / "benchmarks" / f"{name}.py"), *args],
                          capture_output=True, text=True, timeout=timeout,
                          # this process's MPI (imported above) put its singleton's variables
                          # in the C environment; a child mpiexec must not inherit them
                          env=dict(os.environ))
    if proc.returncode != 0:
        pytest.fail(f"benchmarks/{name}.py failed (rc {proc.returncode}):\n"
                    f"{proc.stdout[-2000:]}\n{proc.stderr[-4000:]}", pytrace=False)


@pytest.mark.slow
@pytest.mark.mpi
def test_weak_scaling_script(tmp_path):
    doc, js = tmp_path / "ws.md", tmp_path / "ws.json"
    run_benchmark("weak_scaling", "--ranks", "1", "2", "--per-rank", "2000", "--big", "0",
                  "--json", str(js), "--doc", str(doc), "--timeout", "240")
    data = json.loads(js.read_text())
    one, two = data["runs"]
    assert (one["ranks"], two["ranks"]) == (1, 2)
    assert two["interior_particles"] == 2 * one["interior_particles"] == 4000
    # one rank has no halo and no ghosts; on two, every ghost column of A is an interior
    # particle of the other rank, so it must have come in the halo
    assert one["halo_particles"] == 0 and one["summary"]["ghosts_max"] == 0
    ghosts = sum(r["ghosts"] for r in two["per_rank_data"])
    assert 0 < ghosts <= two["halo_particles"]
    assert [r["ghost_neighbours"] for r in two["per_rank_data"]] == [1, 1]
    rows = [r["rows"] for r in two["per_rank_data"]]
    assert sum(rows) == 4000 and min(rows) > 0
    # u3, lsq on Halton: δ 1.92e-3 at 2000 and 9.46e-4 at 4000 measured; bands ~3x each way
    assert 6e-4 < one["delta"] < 6e-3 and 3e-4 < two["delta"] < 3e-3
    assert one["iterations"] > 0 and two["iterations"] > 0
    # and independently: the same particles solved in this process on one rank (the
    # answer does not depend on the rank count)
    for r in (one, two):
        parts = sphpetsc.make_particles(MPI.COMM_SELF, sphpetsc.UnitSquare(),
                                        r["interior_particles"])
        ref = sphpetsc.solve(parts, sphpetsc.get_problem("u3"), sphpetsc.get_method("lsq"))
        assert r["delta"] == pytest.approx(ref.delta, rel=1e-5), r["ranks"]
    proj = data["projection"]
    # the stage that bounds the projection is one of the stages the runs measured
    assert proj["bound"] in one["summary"]["us_per_particle_cpu"]
    assert set(proj["us_per_particle_cpu"]) == set(one["summary"]["us_per_particle_cpu"])
    text = doc.read_text()
    assert "Running across nodes" in text and "mpiexec --hostfile" in text


@pytest.mark.slow
@pytest.mark.mpi
def test_preconditioner_script(tmp_path):
    doc, js = tmp_path / "pc.md", tmp_path / "pc.json"
    run_benchmark("preconditioner", "--particles", "3000", "--schemes", "lsq", "--pmats",
                  "A", "robust", "--repeat", "1", "--no-amg-stats", "--fresh",
                  "--json", str(js), "--doc", str(doc))
    runs = {r["pmat"]: r for r in json.loads(js.read_text())["runs"]}
    a, rob = runs["A"], runs["robust"]
    # P changes the preconditioner only: the same A, solved to rtol 1e-12, gives the same δ
    assert rob["delta"] == pytest.approx(a["delta"], rel=1e-6)
    assert a["pmat_nonzeros"] is None and a["build_p_s"] == 0.0
    assert 0 < rob["pmat_nonzeros"] < a["nonzeros"]  # robust's P is sparser than lsq's A
    assert rob["build_p_s"] > 0
    assert "| 3,000 | robust |" in doc.read_text()


@pytest.mark.mpi
def test_moving_bench_through_scripts_bench(tmp_path):
    """``scripts/bench --moving``, the issue's moving-particle bench from a checkout: two
    ranks, steps against fresh solves on the same positions, the page and JSON written
    where the flags say (not into docs/)."""
    doc, js = tmp_path / "moving.md", tmp_path / "moving.json"
    proc = subprocess.run([str(ROOT / "scripts" / "bench"), "--moving", "--particles", "2000",
                           "--steps", "2", "--modes", "1", "--doc", str(doc), "--json", str(js)],
                          capture_output=True, text=True, timeout=600, env=dict(os.environ),
                          cwd=tmp_path)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-4000:]
    data = json.loads(js.read_text())
    assert data["ranks"] == 2 and data["particles"] == 2000 and data["steps_done"] == 2
    steps = data["modes"][0]["steps"]
    assert [s["step"] for s in steps] == [1, 2]
    # a step's rows are a fresh assembly's on the same positions: the same u to round-off
    assert max(s["u_difference"] for s in steps) < 1e-10
    assert all(0 < s["iterations"] <= 60 and s["delta"] < 1e-3 for s in steps)
    assert "a fresh solve" in doc.read_text()
