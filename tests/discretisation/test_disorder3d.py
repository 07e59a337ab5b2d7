"""Disordered particles in 3D (sphpetsc.particles.sets3d) with serial3d's rows: the
local h (smoothing3d) and the Lebesgue refit, which the 2D issue's rule carries over."""

from dataclasses import replace

import numpy as np
import pytest

from sphpetsc.discretisation.serial3d import PRESETS, Scheme3D, assemble, relative_error, solve
from sphpetsc.discretisation.smoothing3d import local_spacing3d
from sphpetsc.geometry.solids import Box
from sphpetsc.particles.arrays3d import from_arrays3d
from sphpetsc.particles.layouts3d import generate
from sphpetsc.particles.sets3d import particle_set3d
from sphpetsc.problems.solutions3d import SOLUTIONS3D

PR = SOLUTIONS3D["p3"]


def test_sets3d_inside_seeded_and_clustered():
    a = particle_set3d("clustered", Box(), 2000, seed=4)
    assert a.shape == (2000, 3) and np.all(Box().distance(a) > 0)
    assert np.array_equal(a, particle_set3d("clustered", Box(), 2000, seed=4))
    from scipy.spatial import cKDTree

    # clumps: the median nearest-neighbour distance is well below a uniform set's
    d_c = np.median(cKDTree(a).query(a, 2)[0][:, 1])
    r = particle_set3d("random", Box(), 2000, seed=4)
    d_r = np.median(cKDTree(r).query(r, 2)[0][:, 1])
    assert d_c < 0.7 * d_r  # measured 0.027 against 0.043
    with pytest.raises(ValueError, match="kind must be one of"):
        particle_set3d("graded", Box(), 10)


def test_local_spacing_is_the_mean_spacing_on_a_lattice_and_follows_density():
    p = generate(Box(), 8000, "grid")
    x = p.points[~p.boundary]
    s = local_spacing3d(p.points, x, Box().distance(x))
    assert abs(np.median(s) / p.spacing - 1) < 0.03  # measured 0.981
    assert s.min() > 0.88 * p.spacing and s.max() < 1.05 * p.spacing  # measured 0.908, 1.015
    c = particle_set3d("clustered", Box(), 4000, seed=0)
    sc = local_spacing3d(c, c, Box().distance(c))
    assert sc.max() / sc.min() > 3  # clumps against background


def test_scheme_checks_for_the_new_fields():
    with pytest.raises(ValueError, match="smoothing must be"):
        Scheme3D(smoothing="adaptive")
    with pytest.raises(ValueError, match="lebesgue must be"):
        Scheme3D(lebesgue=0.5)


def _solve(points, scheme):
    p = from_arrays3d(Box(), points)
    system = assemble(p.points, p.boundary, Box(), PR.rhs, PR.exact_values, scheme,
                      spacing=p.spacing)
    u, _ = solve(system, "lu")
    diag, _ = system.row_quality()
    return relative_error(u, PR.exact_values(p.points[system.interior])), diag, system


def test_clustered_particles_need_the_local_h():
    pts = particle_set3d("clustered", Box(), 1500, seed=0)
    d_global, diag, _ = _solve(pts, PRESETS["lsq4p"])
    rule = replace(PRESETS["lsq4p"], smoothing="local", lebesgue=20.0)
    d_local, diag_l, system = _solve(pts, rule)
    # measured 1.6e7 with 149 rows of a_ii ≤ 0, against 4.0e-6 and none
    assert d_global > 1.0 and (diag <= 0).sum() > 50
    assert d_local < 2e-5 and (diag_l <= 0).sum() == 0 and system.widened > 0
