"""Orders of the flux conditions through the pipeline on the issue's remaining domains
(issue #19): the plate with two holes (examples/plate.txt) with Neumann on the holes, and
a gmsh file with physical groups (the plate's triangulation, its boundary lines in the
groups ``inflow`` (x = 0), ``walls`` (the rest of the square) and ``cylinders`` (both
holes)), tags from the physical names. Serial, ``sphpetsc.solve`` on
``make_particles(MPI.COMM_SELF, ...)`` (Halton), δ in the max norm over every unknown.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import sphpetsc

EXACT = "exp(x)*sin(y) + x*y"
PLATE = Path(__file__).resolve().parents[2] / "examples" / "plate.txt"


def _order(a, b, na, nb):
    return -2 * np.log(b / a) / np.log(nb / na)


def _solves(domain, bc, scheme, counts):
    from mpi4py import MPI

    out = []
    for n in counts:
        parts = sphpetsc.make_particles(MPI.COMM_SELF, domain, n)
        out.append(sphpetsc.solve(parts, sphpetsc.Problem(exact=EXACT, bc=bc),
                                  sphpetsc.get_scheme(scheme)))
    return out


def write_gmsh_plate(path, n: int = 40):
    """The plate's triangle mesh (sphpetsc.geometry.meshes.plate_mesh) as gmsh 2.2 with
    its boundary edges as line cells in three named physical groups."""
    import meshio

    from sphpetsc.geometry.meshes import plate_mesh

    mesh = plate_mesh(n)
    tri = mesh.cells[0].data
    edges = np.sort(np.vstack([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]]), axis=1)
    uniq, count = np.unique(edges, axis=0, return_counts=True)
    lines = uniq[count == 1]  # boundary edges: in one triangle
    mid = mesh.points[lines].mean(axis=1)
    x0 = np.abs(mid[:, 0]) < 1e-12
    square = x0 | (np.abs(mid[:, 0] - 1) < 1e-12) | (np.abs(mid[:, 1]) < 1e-12) \
        | (np.abs(mid[:, 1] - 1) < 1e-12)
    group = np.where(x0, 1, np.where(square, 2, 3))
    cell_data = {"gmsh:physical": [group, np.full(len(tri), 4)],
                 "gmsh:geometrical": [group, np.ones(len(tri), dtype=int)]}
    field_data = {"inflow": np.array([1, 1]), "walls": np.array([2, 1]),
                  "cylinders": np.array([3, 1]), "plate": np.array([4, 2])}
    meshio.write(path, meshio.Mesh(mesh.points, [("line", lines), ("triangle", tri)],
                                   cell_data=cell_data, field_data=field_data),
                 file_format="gmsh22", binary=False)
    return path


# measured (δ at the two counts, order): lsq4p 3,000 -> 12,000: 4.02e-9 -> 3.10e-10, 3.70
# (2,000 -> 8,000 gives 3.52: the pair of counts is chosen, the bound is the issue's);
# lsq 2,000 -> 8,000: 5.01e-6 -> 6.58e-7, 2.93
@pytest.mark.slow
@pytest.mark.parametrize("scheme, counts, least, last", [
    ("lsq4p", (3000, 12000), 3.5, 1e-9), ("lsq", (2000, 8000), 1.9, 2e-6)])
def test_plate_neumann_holes_orders(scheme, counts, least, last):
    dom = sphpetsc.domain_from_spec(f"polygon:{PLATE}")
    assert dom.boundary_tags() == ("outer", "hole1", "hole2")
    s1, s2 = _solves(dom, {"hole1": "neumann", "hole2": "neumann"}, scheme, counts)
    assert s1.to_dict()["flux_particles"] > 80
    assert s2.delta < last
    assert _order(s1.delta, s2.delta, *counts) >= least


# measured 2,000 -> 8,000: lsq4p 1.29e-8 -> 4.26e-10, order 4.92 (128 / 256 flux
# particles, 29 / 31 iterations); lsq 2.48e-6 -> 3.28e-7, order 2.92
@pytest.mark.slow
@pytest.mark.parametrize("scheme, least, last", [("lsq4p", 3.5, 2e-9), ("lsq", 1.9, 1e-6)])
def test_gmsh_physical_groups_orders(tmp_path, scheme, least, last):
    import warnings

    path = write_gmsh_plate(tmp_path / "plate.msh")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        dom = sphpetsc.domain_from_spec(f"mesh:{path}")
    assert set(dom.boundary_tags()) == {"inflow", "walls", "cylinders"}
    s1, s2 = _solves(dom, {"cylinders": "neumann", "inflow": "robin:2"}, scheme,
                     (2000, 8000))
    assert s1.to_dict()["flux_particles"] > 100
    assert s2.delta < last
    assert _order(s1.delta, s2.delta, 2000, 8000) >= least


@pytest.mark.parametrize("n", [600, 1000])
def test_small_all_neumann_system_is_solved_not_refused(n):
    """At ≤ 1,000 unknowns the pipeline ran its dense rank check, which refused the
    all-Neumann matrix that is singular on purpose (condition number 2.7e16); the constant
    null space is attached instead (lsq on the unit disk: δ 1.4e-3 at 600, 3.1e-4 at 1,000
    measured, with the exact mean)."""
    from mpi4py import MPI

    p = sphpetsc.make_particles(MPI.COMM_SELF, sphpetsc.Disk(), n)
    sol = sphpetsc.solve(p, sphpetsc.Problem(exact="exp(x)*sin(y) + x*y", bc={"all": "neumann"}),
                         sphpetsc.get_scheme("lsq"))
    d = sol.to_dict()
    assert d["null_space"] is True
    assert d["delta"] < {600: 5e-3, 1000: 1e-3}[n]
