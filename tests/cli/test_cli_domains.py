"""The command line on users' own domains, problems and particles (2 ranks)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import run_mpi

from sphpetsc.geometry.meshes import write_plate_mesh

pytestmark = pytest.mark.mpi


def _solve(tmp_path, *args, check=True):
    summary = tmp_path / "summary.json"
    proc = run_mpi(2, ["-m", "sphpetsc", "--quiet", "--no-output", "--summary", str(summary),
                       *args], timeout=240, cwd=tmp_path, check=check)
    info = json.loads(summary.read_text()) if summary.exists() else None
    return proc, info


def test_annulus_with_exact_expression_and_plot(tmp_path):
    png = tmp_path / "annulus.png"
    _, info = _solve(tmp_path, "--domain", "annulus:0,0,0.3,1", "--exact",
                     "log(sqrt(x**2+y**2)) + x*y**2", "--particles", "8000", "--plot", str(png))
    assert info["delta"] < 1e-4  # 1.1e-5 measured at 20,000
    assert info["boundary_particles"] > 300  # both circles
    data = png.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000


def test_mesh_with_holes(tmp_path):
    mesh = write_plate_mesh(tmp_path / "plate.msh", n=24)  # the size the test was set for
    _, info = _solve(tmp_path, "--domain", f"mesh:{mesh}", "--exact",
                     "sin(3*x)*cos(2*y) + x**2", "--particles", "8000")
    assert info["delta"] < 1e-3
    _, lin = _solve(tmp_path, "--domain", f"mesh:{mesh}", "--exact", "x + y",
                    "--particles", "3000")
    assert lin["delta"] < 1e-10


def test_smoothing_and_boundary_flags_reach_the_scheme(tmp_path):
    """--smoothing local --boundary floor on the L shape: the scheme the summary records,
    and an answer as good as the defaults' (1.0e-5 measured against 9.6e-6 at 4,000)."""
    _, info = _solve(tmp_path, "--domain", "lshape", "--exact", "sin(2*x)*exp(y)",
                     "--particles", "4000", "--smoothing", "local", "--boundary", "floor")
    params = info["scheme_parameters"]
    assert params["smoothing"] == "local" and params["boundary"] == "floor"
    assert info["delta"] < 3e-5


def test_particles_file_vtu(tmp_path):
    import meshio
    from scipy.stats import qmc

    inner = qmc.Halton(2, seed=4).random(5000) * 0.998 + 0.001
    t = np.arange(200) / 200
    bnd = np.vstack([np.column_stack([t, 0 * t]), np.column_stack([1 + 0 * t, t]),
                     np.column_stack([1 - t, 1 + 0 * t]), np.column_stack([0 * t, 1 - t])])
    pts = np.vstack([inner, bnd])
    flag = np.r_[np.zeros(len(inner)), np.ones(len(bnd))].astype(np.int32)
    f = tmp_path / "particles.vtu"
    meshio.write(f, meshio.Mesh(np.column_stack([pts, 0 * pts[:, 0]]),
                                [("vertex", np.arange(len(pts))[:, None])],
                                point_data={"boundary": flag}))
    _, info = _solve(tmp_path, "--particles-file", str(f), "--domain", "square",
                     "--exact", "x + y")
    assert info["interior_particles"] == 5000 and info["boundary_particles"] == 800
    assert info["delta"] < 1e-10
    _, info = _solve(tmp_path, "--particles-file", str(f), "--domain", "square",
                     "--exact", "sin(2*pi*x)*sin(2*pi*y)")
    assert info["delta"] < 2e-3


@pytest.mark.parametrize("args,needle", [
    (["--exact", "__import__('os').system('touch pwned')"], "exact"),
    (["--exact", "x.real"], "exact"),
    (["--f", "sin(x"], "f"),
    (["--domain", "disk:0,0"], "disk"),
    (["--domain", "hexagon"], "hexagon"),
    (["--particles-file", "missing.npy"], "missing.npy"),
    (["--plot", "u.pdf"], "--plot"),
], ids=["import", "attribute", "syntax", "disk-args", "unknown-domain", "no-file", "plot"])
def test_bad_input_is_one_line(tmp_path, args, needle):
    proc, _ = _solve(tmp_path, "--particles", "500", *args, check=False)
    assert proc.returncode != 0
    mine = [ln for ln in proc.stderr.splitlines() if ln.startswith("sphpetsc: error:")]
    assert len(mine) == 1, proc.stderr
    assert needle in mine[0] and "Traceback" not in proc.stderr
    assert not (tmp_path / "pwned").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == []
