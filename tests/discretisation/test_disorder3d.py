"""Disordered particles in 3D (sphpetsc.particles.sets3d) with the product's 3D rows: the
local h (sphpetsc.discretisation.smoothing, 32 neighbours in 3D) and the refits of poor
rows and of fits above the Lebesgue bound, which the 2D issue's rule carries over."""

from dataclasses import replace

import numpy as np
import pytest

from sphpetsc.discretisation.quality import row_quality
from sphpetsc.discretisation.schemes import get_scheme
from sphpetsc.discretisation.serial import solve_serial
from sphpetsc.discretisation.smoothing import local_spacing
from sphpetsc.geometry.solids import Box
from sphpetsc.particles.arrays import from_arrays
from sphpetsc.particles.layouts import generate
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
    s = local_spacing(p.points, p.ids, Box())[0][~p.boundary]
    assert abs(np.median(s) / p.spacing - 1) < 0.03  # measured 0.977
    assert s.min() > 0.88 * p.spacing and s.max() < 1.05 * p.spacing  # measured 0.903, 1.015
    c = from_arrays(Box(), particle_set3d("clustered", Box(), 4000, seed=0))
    sc = local_spacing(c.points, c.ids, Box())[0][~c.boundary]
    assert sc.max() / sc.min() > 3  # clumps against background: measured 9.5


def _solve(points, scheme):
    p = from_arrays(Box(), points)
    sol = solve_serial(p, PR, scheme, workers=1)
    diag, _ = row_quality(sol.rows)
    return sol.delta, diag, np.diff(sol.rows.indptr)


@pytest.mark.parametrize("smoothing", ["global", "local"])
def test_clustered_particles_converge_with_refits(smoothing):
    """The serial prototype (serial3d, no poor-row refits) measured 1.6e7 with 149 rows of
    a_ii ≤ 0 here with the global h; the product's rows refit those rows to more
    neighbours (quality.POOR_ROW_RATIO) and converge with either h: measured 6.2e-6
    (global) and 6.9e-6 (local), no a_ii ≤ 0, 1,093 and 1,101 rows refitted."""
    pts = particle_set3d("clustered", Box(), 1500, seed=0)
    d, diag, nnz = _solve(pts, replace(get_scheme().in_dimension(3), smoothing=smoothing))
    # a row of fits to 85 neighbours has at most 85 interior columns: more is a refit
    assert d < 2e-5 and (diag <= 0).sum() == 0 and (nnz > 85).sum() > 300
