"""Neumann, Robin, all-Neumann, variable k and flagged Dirichlet particles through the
pipeline (issue #19): orders with explicit tolerances, the null-space solve, gradients,
1/2/3 ranks by id, a hydrostatic tank, and the CLI's bad input."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from conftest import run_mpi, run_mpi_json

import sphpetsc
from sphpetsc.problems.conditions import Neumann

EXACT = "exp(x)*sin(y) + x*y"
NEUMANN2 = {"left": "neumann", "top": "neumann"}


def _solve(domain, n, bc, scheme="lsq4p", k=None):
    from mpi4py import MPI

    parts = sphpetsc.make_particles(MPI.COMM_SELF, domain, n)
    sol = sphpetsc.solve(parts, sphpetsc.Problem(exact=EXACT, bc=bc, k=k),
                         sphpetsc.get_scheme(scheme))
    return sol, sol.gradient_error()


def _order(a, b, na, nb):
    return -2 * np.log(b / a) / np.log(nb / na)


@pytest.mark.parametrize("scheme, least, k", [("lsq4p", 3.5, None), ("lsq", 1.9, None),
                                              ("lsq4p", 3.5, "1 + 0.5*sin(2*x)*cos(y)")])
def test_square_two_neumann_sides_orders(scheme, least, k):
    """δ over every unknown (the Neumann particles' recovered values too)."""
    (s1, g1), (s2, g2) = (_solve(sphpetsc.UnitSquare(), n, NEUMANN2, scheme, k)
                          for n in (2000, 8000))
    assert s1.to_dict()["flux_particles"] > 50
    assert _order(s1.delta, s2.delta, 2000, 8000) >= least
    if scheme == "lsq4p":
        assert s2.delta < 1e-8
        assert _order(g1, g2, 2000, 8000) >= 3.0  # gradients of the default
        assert s2.iterations < 60


def test_disk_all_neumann_null_space():
    """Constant null space + the transposed one: δ after normalising to the exact mean,
    a tiny mismatch for exact data, iterations near Dirichlet's."""
    sol, _ = _solve(sphpetsc.Disk(), 5000, {"all": "neumann"})
    d = sol.to_dict()
    assert d["null_space"] is True
    assert abs(d["mismatch"]) < 1e-7
    assert sol.delta < 1e-6
    assert sol.iterations < 80


def test_annulus_robin_inside():
    sol, gerr = _solve(sphpetsc.Annulus(), 5000, {"inner": "robin:2"})
    assert sol.delta < 5e-8 and gerr < 5e-7
    assert sol.to_dict()["null_space"] is False


def test_box_neumann_face_3d():
    """3D through the pipeline: the flux rows on the scheme's ball rule (Scheme.row_nodes);
    δ 3.28e-6 -> 9.40e-7 at 2,000 -> 5,000 (order 4.1 in N^(-1/3)), 144 and 256 flux
    particles, 33 and 37 iterations measured."""
    from sphpetsc.geometry.solids import Box

    parts = {}
    for n in (2000, 5000):
        from mpi4py import MPI

        p = sphpetsc.make_particles(MPI.COMM_SELF, Box(), n)
        parts[n] = sphpetsc.solve(p, sphpetsc.Problem(exact="exp(x)*sin(y)*cos(z) + x*y*z",
                                                      bc={"x0": "neumann"}))
    s1, s2 = parts[2000], parts[5000]
    assert s1.to_dict()["scheme_parameters"]["quadrature"] == 77  # the ball rule
    assert s1.to_dict()["flux_particles"] > 100
    assert s2.delta < 2e-6
    assert -3 * np.log(s2.delta / s1.delta) / np.log(5000 / 2000) >= 3.5
    assert s2.gradient().shape[1] == 3


def test_hydrostatic_tank_round_off():
    """Walls Neumann with ∂p/∂n = ρ g·n, the top row flagged p = 0 (as ISPH holds its
    free surface): p = ρ g (H − y) to round-off."""
    from mpi4py import MPI

    rho, grav, height = 1000.0, 9.81, 1.0
    parts = sphpetsc.make_particles(MPI.COMM_SELF, sphpetsc.UnitSquare(), 3000)
    top = parts.tag_names.index("top")
    flag = parts.boundary & (parts.tags == top)
    parts = replace(parts, dirichlet=flag, dirichlet_values=np.where(flag, 0.0, np.nan))
    gn = Neumann(lambda p, n: -rho * grav * n[:, 1])
    problem = sphpetsc.Problem(f=lambda x, y: 0.0 * x, g=lambda x, y: 0.0 * x,
                               exact=lambda x, y: rho * grav * (height - y),
                               bc={"left": gn, "right": gn, "bottom": gn, "top": gn})
    sol = sphpetsc.solve(parts, problem)
    assert sol.delta < 1e-10
    own_flag = sol.particles.dirichlet  # the particles in curve order
    assert own_flag.sum() == flag.sum() and np.all(sol.u[own_flag] == 0.0)
    grad = sol.gradient()
    assert np.abs(grad[:, 1] + rho * grav).max() < 1e-6 * rho * grav


def test_refused_pairings():
    from mpi4py import MPI

    parts = sphpetsc.make_particles(MPI.COMM_SELF, sphpetsc.UnitSquare(), 500)
    with pytest.raises(ValueError, match="cannot carry Neumann or Robin rows"):
        sphpetsc.solve(parts, sphpetsc.Problem(exact=EXACT, bc=NEUMANN2),
                       sphpetsc.get_scheme("paper"))
    with pytest.raises(ValueError, match="a variable k needs one fit per particle"):
        sphpetsc.solve(parts, sphpetsc.Problem(exact=EXACT, k="1 + x"),
                       sphpetsc.get_scheme("lsq"))


@pytest.mark.mpi
def test_conditions_agree_on_one_two_three_ranks():
    """u by id to 1e-10 of max |u| (the KSP's tolerance), ∇u to 1e-9, for each
    condition."""
    runs = {n: run_mpi_json(n, "conditions_ranks", 1500, timeout=240)[0] for n in (1, 2, 3)}
    for case, ref in runs[1].items():
        u1, g1 = np.array(ref["u"]), np.array(ref["grad"])
        for n in (2, 3):
            other = runs[n][case]
            assert other["ids"] == ref["ids"]
            assert np.abs(np.array(other["u"]) - u1).max() < 1e-10 * np.abs(u1).max(), case
            assert np.abs(np.array(other["grad"]) - g1).max() < 1e-9 * np.abs(g1).max(), case
            assert other["flux"] == ref["flux"] > 0


@pytest.mark.mpi
@pytest.mark.parametrize("args, msg", [
    (["--bc", "side:neumann"], "unknown boundary tag 'side'; this domain's tags are all, "
                               "left, right, bottom, top"),
    (["--bc", "left:slip"], "unknown boundary condition kind 'slip'"),
    (["--bc", "left:robin:0"], "a Robin condition needs a number alpha > 0, got alpha=0.0"),
    (["--k", "x - 0.5"], "the coefficient k must be > 0 in D; k = "),
])
def test_cli_bad_conditions_exit_2_nothing_written(tmp_path, args, msg):
    proc = run_mpi(2, ["-m", "sphpetsc", "--particles", "300", "--exact", EXACT,
                       "--output", str(tmp_path / "out"), *args], check=False, cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.startswith("sphpetsc: error")]
    assert len(lines) == 1 and msg in lines[0], proc.stderr
    assert not (tmp_path / "out").exists()


@pytest.mark.mpi
def test_cli_neumann_square_two_ranks(tmp_path):
    import json

    proc = run_mpi(2, ["-m", "sphpetsc", "--particles", "3000", "--exact", EXACT, "--bc",
                       "left:neumann", "--bc", "top:neumann", "--quiet", "--output",
                       str(tmp_path / "sq.pvtu"), "--summary", str(tmp_path / "s.json")],
                   cwd=tmp_path)
    d = json.loads((tmp_path / "s.json").read_text())
    assert d["delta"] < 1e-7 and d["flux_particles"] > 50 and d["grad_error"] < 1e-6
    assert proc.returncode == 0
    import meshio

    m = meshio.read(tmp_path / "sq_p0.vtu") if (tmp_path / "sq_p0.vtu").exists() else None
    if m is None:
        m = meshio.read(next(tmp_path.glob("*.vtu")))
    assert m.point_data["grad_u"].shape[1] == 3 and "grad_error" in m.point_data


@pytest.mark.mpi
def test_cli_c_term_two_ranks(tmp_path):
    """--c: f = Δu − c u is derived with c, and c/k joins the rows' diagonal (a c the
    rows ignored would leave δ of order 1). Serially at 3,000 particles with Neumann on
    the left: δ 9.7e-9, 28 iterations, gradient error 5.1e-8."""
    import json

    proc = run_mpi(2, ["-m", "sphpetsc", "--particles", "3000", "--exact", EXACT, "--c",
                       "2 + x", "--bc", "left:neumann", "--quiet", "--output",
                       str(tmp_path / "c.pvtu"), "--summary", str(tmp_path / "s.json")],
                   cwd=tmp_path)
    assert proc.returncode == 0
    d = json.loads((tmp_path / "s.json").read_text())
    assert d["delta"] < 5e-8 and d["flux_particles"] > 20 and d["grad_error"] < 5e-7


def _curved_tank(n, flag=True):
    """The tank [0, 1] × [0, 1.2] whose particles on or above the free surface
    y = 1 + 0.08 sin(2πx) are flagged Dirichlet with the manufactured
    p = 9.81 (1.1 − y) + ½ eˣ cos 2y (given by from_arrays(dirichlet=, values=)), the
    walls Neumann with ∂p/∂n exact. Above the surface f is wrong by 1e3 and the top's g
    is 0: only the flags hold p there."""
    from sphpetsc.particles.arrays import from_arrays

    def surface(x):
        return 1.0 + 0.08 * np.sin(2 * np.pi * x)

    def exact(x, y):
        return 9.81 * (1.1 - y) + 0.5 * np.exp(x) * np.cos(2 * y)

    def f(x, y):  # Δp = -3/2 eˣ cos 2y below the surface
        return -1.5 * np.exp(x) * np.cos(2 * y) + np.where(y >= surface(x), 1e3, 0.0)

    def grad(x, y):
        return np.column_stack([0.5 * np.exp(x) * np.cos(2 * y),
                                -9.81 - np.exp(x) * np.sin(2 * y)])

    gn = Neumann(lambda p, nrm: np.sum(grad(p[:, 0], p[:, 1]) * nrm[:, :2], axis=1))
    dom = sphpetsc.Rectangle(0.0, 0.0, 1.0, 1.2)
    made = sphpetsc.generate(dom, n)
    inner, bnd = made.points[~made.boundary], made.points[made.boundary]
    pts = np.vstack([inner, bnd])
    mask = pts[:, 1] >= surface(pts[:, 0])
    values = np.where(mask, exact(pts[:, 0], pts[:, 1]), np.nan)
    parts = (from_arrays(dom, inner, bnd, dirichlet=mask, values=values) if flag
             else from_arrays(dom, inner, bnd))
    problem = sphpetsc.Problem(f=f, g=lambda x, y: 0.0 * x, exact=exact,
                               bc={t: gn for t in ("left", "right", "bottom")})
    sol = sphpetsc.solve(parts, problem)
    own = sol.particles
    below = ~own.dirichlet if flag else np.ones(len(sol.u), dtype=bool)
    xy = own.points[below]
    gerr = np.abs(sol.gradient()[below, :2] - grad(xy[:, 0], xy[:, 1])).max()
    return sol, int(mask.sum()), gerr


@pytest.mark.slow
def test_tank_curved_free_surface_manufactured():
    """Measured (lsq4p, Halton): 2,000 -> 8,000 particles, 394 / 1,451 flagged, δ
    1.78e-7 -> 7.73e-9 (order 4.5), 35 / 37 iterations, ∇p error below the surface
    1.18e-5 -> 3.26e-7; without the flags δ = 2.17."""
    (s1, m1, g1), (s2, m2, g2) = _curved_tank(2000), _curved_tank(8000)
    for sol, m in ((s1, m1), (s2, m2)):
        own = sol.particles.dirichlet
        assert own.sum() == m > 300
        xy = sol.particles.points[own]
        assert np.array_equal(sol.u[own], 9.81 * (1.1 - xy[:, 1])
                              + 0.5 * np.exp(xy[:, 0]) * np.cos(2 * xy[:, 1]))
    assert s1.delta < 5e-7 and s2.delta < 2e-8
    assert -2 * np.log(s2.delta / s1.delta) / np.log(4) >= 3.5
    assert g2 < g1 / 8 and g2 < 1e-6
    assert _curved_tank(2000, flag=False)[0].delta > 1.0  # the flags are what holds p
