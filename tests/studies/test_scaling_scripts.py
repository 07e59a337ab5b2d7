"""The weak-scaling and preconditioning-matrix benchmarks, run end to end at tiny N.

Each runs its ``mpiexec`` job(s) and writes its page and JSON to a temporary folder; the
checks are on counts and errors, never on times.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest
from mpi4py import MPI

import sphpetsc

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "benchmarks"))

import preconditioner  # noqa: E402
import weak_scaling  # noqa: E402


@pytest.mark.slow
@pytest.mark.mpi
def test_weak_scaling_script(tmp_path):
    doc, js = tmp_path / "ws.md", tmp_path / "ws.json"
    assert weak_scaling.main(["--ranks", "1", "2", "--per-rank", "2000", "--big", "0",
                              "--json", str(js), "--doc", str(doc), "--timeout", "240"]) == 0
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
    assert proj["bound"] in weak_scaling.STAGES
    text = doc.read_text()
    assert "Running across nodes" in text and "mpiexec --hostfile" in text


@pytest.mark.slow
@pytest.mark.mpi
def test_preconditioner_script(tmp_path):
    doc, js = tmp_path / "pc.md", tmp_path / "pc.json"
    assert preconditioner.main(["--particles", "3000", "--schemes", "lsq", "--pmats", "A",
                                "robust", "--repeat", "1", "--no-amg-stats", "--fresh",
                                "--json", str(js), "--doc", str(doc)]) == 0
    runs = {r["pmat"]: r for r in json.loads(js.read_text())["runs"]}
    a, rob = runs["A"], runs["robust"]
    # P changes the preconditioner only: the same A, solved to rtol 1e-12, gives the same δ
    assert rob["delta"] == pytest.approx(a["delta"], rel=1e-6)
    assert a["pmat_nonzeros"] is None and a["build_p_s"] == 0.0
    assert 0 < rob["pmat_nonzeros"] < a["nonzeros"]  # robust's P is sparser than lsq's A
    assert rob["build_p_s"] > 0
    assert "| 3,000 | robust |" in doc.read_text()
