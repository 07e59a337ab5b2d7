"""CLI flags that had no test (issue 21.7): --degree, --neighbours, --kernel, --pmat, --f/--g
of the solver, and the convergence study's --counts, --seed, --fit-points,
--max-highorder-particles, --no-plots and --replot. Each flag is checked by its effect:
in the summary's scheme parameters and δ, in the stage times, or in the solution that
read_solution gives back (not in the code that parsed it)."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
from conftest import run_mpi

from sphpetsc.io.output import read_solution

pytestmark = pytest.mark.mpi

BASE = ["-m", "sphpetsc", "--particles", "800", "--quiet"]


def _summary(tmp_path, *flags, ranks=2) -> dict:
    path = tmp_path / "s.json"
    run_mpi(ranks, [*BASE, "--no-output", "--summary", str(path), *flags], timeout=180)
    return json.loads(path.read_text())


def test_degree_neighbours_and_kernel_reach_the_scheme(tmp_path):
    lsq = _summary(tmp_path, "--scheme", "lsq")
    quad = _summary(tmp_path, "--scheme", "lsq", "--degree", "2", "--neighbours", "12")
    assert (lsq["scheme_parameters"]["degree"], lsq["scheme_parameters"]["neighbours"]) != (2, 12)
    assert quad["scheme_parameters"]["degree"] == 2
    assert quad["scheme_parameters"]["neighbours"] == 12
    # the fit of lower degree is less accurate (u3 at 800, measured: 5.4e-3 → 1.3e-2)
    assert quad["delta"] > 1.5 * lsq["delta"]
    lsq4 = _summary(tmp_path, "--scheme", "lsq4")
    plain = _summary(tmp_path, "--scheme", "lsq4", "--kernel", "brookshaw")
    assert lsq4["scheme_parameters"]["kernel"] == "corrected4"
    assert plain["scheme_parameters"]["kernel"] == "brookshaw"
    # without the corrected kernel lsq4 loses its order (measured: 3.6e-4 → 1.2e-2)
    assert plain["delta"] > 5 * lsq4["delta"]


def test_pmat_builds_amg_from_another_matrix_and_keeps_the_answer(tmp_path):
    a = _summary(tmp_path, "--scheme", "lsq")
    p = _summary(tmp_path, "--scheme", "lsq", "--pmat", "robust")
    assert not any(k.startswith("pmat") for k in a["times"])
    assert {"pmat neighbour search", "pmat stencil"} <= set(p["times"])
    # P changes the preconditioner only: the same A to rtol 1e-12 gives the same δ
    assert p["delta"] == pytest.approx(a["delta"], rel=1e-6)
    assert p["iterations"] != a["iterations"]  # measured 12 with A, 21 with robust's P


@pytest.mark.parametrize("f,g", [("0", "x + y"), ("4", "x**2 + y**2")])
def test_f_and_g_give_the_solution_they_describe(tmp_path, f, g):
    out = tmp_path / "u.pvtu"
    run_mpi(2, [*BASE, "--f", f, "--g", g, "--output", str(out),
                "--summary", str(tmp_path / "s.json")], timeout=180)
    info = json.loads((tmp_path / "s.json").read_text())
    assert info["delta"] is None and info["solution"] == f"f={f}, g={g}"
    pts, data = read_solution(out)
    x, y = pts[:, 0], pts[:, 1]
    want = eval(g, {"x": x, "y": y})  # u = g solves Δu = f for both pairs
    # the default scheme reproduces linear and quadratic u to round-off (3e-12 measured)
    assert np.abs(data["u"] - want).max() < 1e-8


def _rows(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_convergence_counts_seed_fit_points_caps_and_replot(tmp_path):
    out = tmp_path / "conv"
    run_mpi(2, ["-m", "sphpetsc", "convergence", "--schemes", "lsq,lsq4", "--layouts",
                "jitter", "--solutions", "u3", "--counts", "400,1600,6400",
                "--max-highorder-particles", "1600", "--seed", "3", "--fit-points", "2",
                "--no-plots", "--output", str(out), "--quiet"], timeout=300)
    rows = _rows(out / "convergence.csv")
    got = {s: sorted(int(r["requested_particles"]) for r in rows if r["scheme"] == s)
           for s in ("lsq", "lsq4")}
    assert got == {"lsq": [400, 1600, 6400], "lsq4": [400, 1600]}  # lsq4 capped at 1600
    assert {r["seed"] for r in rows} == {"3"} and {r["status"] for r in rows} == {"ok"}
    orders = {o["scheme"]: o for o in _rows(out / "orders.csv")}
    assert orders["lsq"]["fit_points"] == "2" and orders["lsq"]["fit_min_particles"] == "1600"
    assert not list(out.glob("*.png"))  # --no-plots
    # the seed reaches the particles: δ is that of seed 3's jitter solved in this process
    from mpi4py import MPI

    import sphpetsc

    ref = sphpetsc.solve(sphpetsc.make_particles(MPI.COMM_SELF, sphpetsc.UnitSquare(), 400,
                                                 layout="jitter", seed=3),
                         sphpetsc.get_problem("u3"), sphpetsc.get_method("lsq"))
    (r400,) = [r for r in rows if r["scheme"] == "lsq" and r["requested_particles"] == "400"]
    assert float(r400["delta"]) == pytest.approx(ref.delta, rel=1e-6)
    # --replot solves nothing: the CSV stays byte-identical, the plots appear
    before = (out / "convergence.csv").read_bytes()
    run_mpi(1, ["-m", "sphpetsc", "convergence", "--replot", "--solutions", "u3",
                "--layouts", "jitter", "--output", str(out), "--quiet"], timeout=120)
    assert (out / "convergence.csv").read_bytes() == before
    assert (out / "convergence_u3.png").stat().st_size > 0


def test_vtu_carries_the_gradient_unless_no_gradient(tmp_path):
    """A Dirichlet run's VTU has grad_u (issue 19: glyphs in ParaView) with its error
    against the exact gradient; --no-gradient leaves both out, and the summary's
    grad_error too."""
    exact = "exp(x)*sin(y) + x*y"
    run_mpi(2, [*BASE, "--exact", exact, "--output", str(tmp_path / "g.pvtu")], timeout=180)
    run_mpi(2, [*BASE, "--exact", exact, "--no-gradient", "--output",
                str(tmp_path / "n.pvtu"), "--summary", str(tmp_path / "n.json")], timeout=180)
    pts, data = read_solution(tmp_path / "g.pvtu")
    x, y = pts[:, 0], pts[:, 1]
    want = np.stack([np.exp(x) * np.sin(y) + y, np.exp(x) * np.cos(y) + x,
                     np.zeros_like(x)], axis=1)
    assert data["grad_u"].shape == (len(pts), 3)
    # lsq4p at 800 particles, 2 ranks: max |grad_u - grad u| measured 2.0e-6
    assert np.abs(data["grad_u"] - want).max() < 6e-6
    assert np.abs(data["grad_error"] - (data["grad_u"] - want)).max() < 1e-12
    _, plain = read_solution(tmp_path / "n.pvtu")
    assert "grad_u" not in plain and "grad_error" not in plain and "u" in plain
    # nor the summary's gradient error: --no-gradient takes no gradient at all
    assert "grad_error" not in json.loads((tmp_path / "n.json").read_text())
