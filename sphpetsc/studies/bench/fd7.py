"""The bench's yardstick in 3D: the 7-point Laplacian on the unit cube's grid, distributed.

The 2D bench measures GMRES + BoomerAMG on the FD5 rows of the pipeline; in 3D the
yardstick is the same solver on the 7-point Laplacian (FD7, the 3D study's baseline,
:mod:`sphpetsc.discretisation.baselines3d`, which is serial scipy). Its rows are written
here straight into PETSc: the m³ interior nodes of the grid of step 1/(m + 1) on the unit
cube, numbered x fastest, each rank a contiguous block of rows (slabs of the cube), with
the problem's g moved into b. Only its KSP time is the yardstick, so no particles, halo
or search are made for it.
"""

from __future__ import annotations

import numpy as np

__all__ = ["fd7_delta", "fd7_grid_size", "fd7_system"]


def fd7_grid_size(n: int) -> int:
    """Interior nodes per axis of the FD7 grid with about ``n`` unknowns (at least 2).

    Examples
    --------
    >>> fd7_grid_size(1_000_000), fd7_grid_size(10)
    (100, 2)
    """
    return max(2, round(n ** (1.0 / 3.0)))


def fd7_system(comm, n: int, problem):
    """The FD7 system −Δ_h u = −f (g moved into b) of about ``n`` unknowns on the unit
    cube, distributed by rows (collective).

    Parameters
    ----------
    comm : mpi4py communicator
    n : int
        About this many unknowns (m³ with m = :func:`fd7_grid_size`).
    problem : Problem3D
        f and g (the exact solution, if any, for δ).

    Returns
    -------
    (A, b, own points (k, 3), own range, unknowns)
        The PETSc matrix and right-hand side, the positions of this rank's unknowns in
        row order, its rows [start, end) and the global count m³.
    """
    from sphpetsc.petsc.solver import build_matrix

    m = fd7_grid_size(n)
    total = m**3
    size, rank = comm.Get_size(), comm.Get_rank()
    start, end = (total * rank) // size, (total * (rank + 1)) // size
    h = 1.0 / (m + 1)
    g = np.arange(start, end, dtype=np.int64)
    ijk = np.stack([g % m, (g // m) % m, g // (m * m)], axis=1)
    pts = (ijk + 1) * h
    rows = len(g)
    cols = np.empty((rows, 7), dtype=np.int64)
    vals = np.empty((rows, 7))
    cols[:, 0] = g
    vals[:, 0] = 6.0 / h**2
    rhs = -problem.rhs(pts)
    stride = (1, m, m * m)
    j = 1
    for axis in range(3):
        for step in (-1, 1):
            nb = ijk[:, axis] + step
            inside = (nb >= 0) & (nb < m)
            cols[:, j] = np.where(inside, g + step * stride[axis], -1)
            vals[:, j] = np.where(inside, -1.0 / h**2, 0.0)
            out = ~inside
            if np.any(out):  # the neighbour is on a face: g there, to the right-hand side
                q = pts[out].copy()
                q[:, axis] += step * h
                rhs[out] += problem.boundary_values(q) / h**2
            j += 1
    order = np.argsort(cols, axis=1, kind="stable")  # columns sorted within each row
    cols = np.take_along_axis(cols, order, axis=1)
    vals = np.take_along_axis(vals, order, axis=1)
    keep = cols >= 0
    indptr = np.zeros(rows + 1, dtype=np.int64)
    np.cumsum(keep.sum(axis=1), out=indptr[1:])
    mat = build_matrix(comm, (start, end), total, indptr, cols[keep], vals[keep])
    b = mat.createVecLeft()
    b.setArray(rhs)
    return mat, b, pts, (start, end), total


def fd7_delta(comm, x, pts: np.ndarray, problem) -> float | None:
    """δ of the FD7 solution ``x`` (a PETSc Vec) against the problem's exact solution
    (:func:`sphpetsc.problems.errors.delta`; None without one; collective)."""
    from sphpetsc.problems import errors

    exact = problem.exact_values(pts)
    return None if exact is None else errors.delta(x.getArray(), exact, comm=comm)
