"""``--plot`` in 3D (issue #20): mid-plane slices of u and |u − u_exact| with the domain's
section (sphpetsc.io.plotting, sphpetsc.geometry.sections)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import run_mpi
from scipy.stats import qmc

from sphpetsc.geometry.sections import mid_planes, section, triangle_plane_segments
from sphpetsc.geometry.solids import Ball, Box, Shell
from sphpetsc.geometry.surface import SurfaceMesh, torus
from sphpetsc.io.plotting import SLAB, mid_plane_slices, plot_solution


def _ball_points(n: int, seed: int = 3) -> np.ndarray:
    p = 2.0 * qmc.Halton(3, seed=seed).random(3 * n) - 1.0
    return p[np.linalg.norm(p, axis=1) < 1.0][:n]


def test_sections_of_the_ball_shell_and_box():
    for axis, c in mid_planes(Ball()):
        (circle,) = section(Ball(), axis, c)
        assert np.abs(np.hypot(*circle.T) - 1.0).max() < 1e-4
    radii = sorted(float(np.hypot(*c.T).mean()) for c in section(Shell(), 2, 0.0))
    assert radii == pytest.approx([0.5, 1.0], abs=1e-4)
    (sq,) = section(Box(), 0, 0.5)  # the square [0, 1]²: its edges exactly, corners cut
    assert sq.min() == pytest.approx(0.0, abs=1e-12) and sq.max() == pytest.approx(1.0)
    assert section(Ball(), 2, 1.5) == []


def test_a_surface_mesh_is_cut_exactly_one_segment_per_triangle():
    v, f = torus(1.0, 0.35, 80, 24)
    mesh = SurfaceMesh(v, f)
    segs = np.asarray(section(mesh, 2, 0.1))
    r = np.hypot(segs[..., 0], segs[..., 1])
    # the plane z = 0.1 cuts the tube in two rings, at R ± sqrt(r² − 0.1²) to the
    # mesh's chords (a polygon of 24 sides round the tube)
    half = np.sqrt(0.35**2 - 0.1**2)
    inner, outer = r[r < 1.0], r[r > 1.0]
    assert inner.min() == pytest.approx(1.0 - half, abs=0.01)
    assert outer.max() == pytest.approx(1.0 + half, abs=0.01)
    tri = mesh.vertices[mesh.faces]
    crossed = (tri[:, :, 2] >= 0.1).any(axis=1) & ~(tri[:, :, 2] >= 0.1).all(axis=1)
    assert len(segs) == crossed.sum() > 0
    # a tetrahedron cut halfway: the three sides of a triangle, of length 1/2 each
    tet = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype=float)
    faces = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    s = triangle_plane_segments(tet[faces], 2, 0.5)
    lengths = sorted(np.linalg.norm(s[:, 1] - s[:, 0], axis=1))
    assert lengths == pytest.approx([0.5, 0.5, np.sqrt(0.5)])


def test_slabs_hold_a_layer_of_particles():
    n = 20_000
    pts = _ball_points(n)
    slices = mid_plane_slices(pts, Ball())
    half = SLAB * (Ball().volume / n) ** (1 / 3)
    # the slab |z| ≤ half holds the fraction (3/2) half (1 − half²/3) of the ball's volume
    expect = n * 1.5 * half * (1 - half**2 / 3)
    for s in slices:
        assert abs(len(s.index) - expect) < 0.1 * expect, (len(s.index), expect)
        assert np.abs(pts[s.index, s.axis] - s.value).max() <= half


def test_plot_solution_3d_draws_the_slices(tmp_path):
    from matplotlib.image import imread

    pts = _ball_points(4000)
    u = pts[:, 0] + pts[:, 1] * pts[:, 2]
    png = plot_solution(tmp_path / "ball.png", pts, u, Ball(), exact=u + 1e-6 * pts[:, 0])
    img = imread(png)
    assert img.shape[1] == 1800 and img.shape[0] > 1000  # two rows of three slices
    colours = np.unique((img[..., :3] * 255).astype(np.uint8).reshape(-1, 3), axis=0)
    assert len(colours) > 200  # colour maps drawn, not an empty canvas
    one_row = imread(plot_solution(tmp_path / "u.png", pts, u, Ball()))
    assert one_row.shape[0] < 0.6 * img.shape[0]
    with pytest.raises(ValueError, match="fewer than 3 particles near the mid-plane"):
        plot_solution(tmp_path / "x.png", pts[np.abs(pts[:, 2]) > 0.5][:50],
                      u[np.abs(pts[:, 2]) > 0.5][:50], Ball())


@pytest.mark.mpi
def test_a_3d_run_with_plot_writes_the_slices(tmp_path):
    png, summary = tmp_path / "shell.png", tmp_path / "s.json"
    run_mpi(2, ["-m", "sphpetsc", "--quiet", "--no-output", "--summary", str(summary),
                "--domain", "shell:0,0,0,0.5,1", "--exact", "x*y + z", "--particles", "3000",
                "--plot", str(png)], timeout=240, cwd=tmp_path)
    info = json.loads(summary.read_text())
    assert info["plot"] == str(png) and info["delta"] < 1e-4
    from matplotlib.image import imread

    img = imread(png)
    assert img.shape[1] == 1800 and img.shape[0] > 1000
    colours = np.unique((img[..., :3] * 255).astype(np.uint8).reshape(-1, 3), axis=0)
    assert len(colours) > 200
