"""The full MPI path: CLI → partition → halo → PETSc → VTU/PVTU, on 1, 2 and 3 ranks."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import run_mpi

from sphpetsc.io.output import read_solution

pytestmark = pytest.mark.mpi

# (scheme, layout): grid layouts stress the id-based tie-breaking (equidistant neighbours,
# cocircular Delaunay vertices); the paper's rule is singular on scattered nodes.
CASES = [("lsq", "halton"), ("lsq", "grid"), ("robust", "grid"), ("robust", "halton"),
         ("paper", "grid")]
RANKS = (1, 2, 3)


def _solve(tmp, ranks, *args, check=True):
    out = tmp / f"out{ranks}"
    summ = tmp / f"summary{ranks}.json"
    proc = run_mpi(ranks, ["-m", "sphpetsc", "--quiet", "--output", str(out) + "/",
                           "--summary", str(summ), *args], timeout=180, check=check)
    if not check:
        return proc, None, None
    info = json.loads(summ.read_text())
    if info["output"] is None:
        return proc, info, None
    return proc, info, read_solution(info["output"])


@pytest.fixture(scope="module", params=CASES, ids=lambda c: f"{c[0]}-{c[1]}")
def solves(request, tmp_path_factory):
    scheme, layout = request.param
    tmp = tmp_path_factory.mktemp(f"{scheme}_{layout}")
    res = {}
    for n in RANKS:
        _, info, (pts, data) = _solve(tmp, n, "--scheme", scheme, "--layout", layout,
                                      "--particles", "1500", "--solution", "u3")
        res[n] = (info, pts, data)
    return res


def _by_id(data):
    order = np.argsort(data["id"])
    return {k: v[order] for k, v in data.items()}


@pytest.mark.slow
def test_same_solution_on_1_2_3_ranks(solves):
    ref = _by_id(solves[1][2])
    for n in RANKS[1:]:
        info, _, data = solves[n]
        d = _by_id(data)
        assert np.array_equal(d["id"], ref["id"])
        assert np.array_equal(d["boundary"], ref["boundary"])
        assert np.max(np.abs(d["u"] - ref["u"])) <= 1e-10, f"{n} ranks differ from 1"
        assert set(np.unique(d["rank"])) == set(range(n))
        assert info["ranks"] == n


@pytest.mark.slow
def test_summary_matches_files_and_is_complete(solves):
    for n in RANKS:
        info, pts, data = solves[n]
        assert info["interior_particles"] + info["boundary_particles"] == len(pts)
        inner = data["boundary"] == 0
        delta = np.max(np.abs(data["u"] - data["u_exact"])[inner]) / np.max(
            np.abs(data["u_exact"][inner]))
        assert delta == pytest.approx(info["delta"], rel=1e-12)
        assert np.allclose(data["error"], data["u"] - data["u_exact"])
        # boundary particles carry g (= exact here)
        assert np.max(np.abs(data["error"][~inner])) < 1e-14
        assert info["mallocs"] == 0, "the CSR insertion must be exactly preallocated"
        assert info["converged_reason"].startswith("CONVERGED")
        for key in ("interior_particles", "boundary_particles", "ranks", "scheme", "delta",
                    "l2_error", "iterations", "residual_norm", "converged_reason", "times",
                    "peak_rss_mb", "output"):
            assert key in info
        assert len(info["peak_rss_mb"]) == n
        # every stage does work on every rank count, so each one's time is positive (a
        # stage that is not timed reads 0); their values are not asserted
        for stage in ("particles", "partition", "halo", "stencil", "assembly", "pc setup",
                      "solve", "output"):
            assert info["times"][stage] > 0.0, stage


@pytest.mark.slow
def test_pvtu_read_by_vtk(solves):
    vtk = pytest.importorskip("vtk")
    from vtk.util.numpy_support import vtk_to_numpy

    info, _, data = solves[3]
    assert info["output"].endswith(".pvtu")
    reader = vtk.vtkXMLPUnstructuredGridReader()
    reader.SetFileName(info["output"])
    reader.Update()
    grid = reader.GetOutput()
    assert grid.GetNumberOfPoints() == info["interior_particles"] + info["boundary_particles"]
    pd = grid.GetPointData()
    u = vtk_to_numpy(pd.GetArray("u"))
    ids = vtk_to_numpy(pd.GetArray("id"))
    order = np.argsort(ids)
    ref = _by_id(data)
    assert np.array_equal(u[order], ref["u"])
    # VTK's reader and meshio's (read_solution) agree on every field, by particle id
    for name in ("u_exact", "error", "f", "h", "rank", "boundary"):
        arr = pd.GetArray(name)
        assert arr is not None, name
        assert np.array_equal(vtk_to_numpy(arr)[order], ref[name]), name


# The paper's rule extrapolates on scattered nodes (nearly singular, GMRES breaks down on
# jitter): it is checked on the grid, the others on scattered nodes too.
@pytest.mark.parametrize("scheme,layout", [("paper", "grid"), ("robust", "grid"),
                                           ("robust", "halton"), ("lsq", "grid"),
                                           ("lsq", "halton")])
def test_u1_exact_through_mpi(tmp_path, scheme, layout):
    _, info, _ = _solve(tmp_path, 2, "--scheme", scheme, "--layout", layout,
                        "--particles", "2000", "--solution", "u1")
    assert info["delta"] <= 1e-10


@pytest.mark.slow
def test_lsq_delta3_matches_serial_core(tmp_path):
    import sphpetsc as s

    _, info, _ = _solve(tmp_path, 2, "--particles", "25600", "--layout", "halton",
                        "--solution", "u3", "--scheme", "lsq", "--no-output")
    dom = s.UnitSquare()
    ref = s.solve_serial(s.generate(dom, 25600, "halton", 0), s.get_problem("u3"),
                         s.get_scheme("lsq"))
    assert info["delta"] == pytest.approx(ref.delta, rel=1e-6)
    assert info["delta"] < 2e-4  # second order: 1.37e-4 measured


def test_petsc_options_reach_the_database(tmp_path):
    proc, info, _ = _solve(tmp_path, 2, "--particles", "800", "--no-output",
                           "-ksp_type", "bcgs", "-ksp_monitor", "-log_view")
    assert info["ksp_type"] == "bcgs"
    assert "KSP Residual norm" in proc.stdout
    for stage in ("partition", "halo", "neighbour search", "stencil", "assembly",
                  "pc setup", "solve"):
        assert f"{stage}:" in proc.stdout, f"log stage {stage!r} missing from -log_view"


def test_diverged_solve_is_an_error(tmp_path):
    proc, _, _ = _solve(tmp_path, 2, "--particles", "2000", "-ksp_max_it", "2",
                        check=False)
    assert proc.returncode == 1
    err = [ln for ln in proc.stderr.splitlines() if ln.startswith("sphpetsc")]
    assert len(err) == 1 and "DIVERGED_MAX_IT" in err[0] and "iterations" in err[0]
    assert "Traceback" not in proc.stderr
    assert not (tmp_path / "out2").exists(), "no output after a failed solve"


BAD = [
    (["--scheme", "fast"], "--scheme"),
    (["--particles", "-5"], "--particles"),
    (["--particles", "lots"], "--particles"),
    (["--kappa", "0"], "--kappa"),
    (["--layout", "hex"], "--layout"),
    (["--quadrature", "9"], "--quadrature"),
    (["--neighbours", "5"], "neighbours"),
    (["--output", "result.txt"], ".pvtu"),
    (["--bogus"], "--bogus"),
]


@pytest.mark.parametrize("args,needle", BAD, ids=[b[1] for b in BAD])
def test_bad_cli_input(tmp_path, args, needle):
    proc = run_mpi(2, ["-m", "sphpetsc", "--quiet", *args], timeout=60, check=False,
                   cwd=tmp_path)
    assert proc.returncode != 0
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    mine = [ln for ln in lines if ln.startswith("sphpetsc: error:")]
    assert len(mine) == 1, proc.stderr
    assert needle in mine[0]
    assert "Traceback" not in proc.stderr
    assert list(tmp_path.iterdir()) == [], "bad input must leave no files"


def test_help_lists_the_flags():
    proc = run_mpi(1, ["-m", "sphpetsc", "--help"], timeout=60)
    for flag in ("--solution", "--particles", "--layout", "--seed", "--scheme", "--quadrature",
                 "--interpolation", "--kappa", "--output", "--summary", "--quiet"):
        assert flag in proc.stdout, flag
    assert "u1" in proc.stdout and "halton" in proc.stdout and "nearest3" in proc.stdout
