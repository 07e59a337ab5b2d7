"""After a solve: u at every particle of a rank (interior from the KSP, known values,
flux values from their rows), the all-Neumann normalisation, and the gradients.

The KSP's unknowns are the interior particles; a flux particle's row u_b − P̃_b(x_b) has
unit diagonal and interior columns only, so u_b = b_b − Σ_m a_bm u_m once the interior
values of the halo are known (one halo update of the solution vector).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sphpetsc.discretisation.conditions import FluxData, gradients
from sphpetsc.pipeline.flux import ConditionRows

__all__ = ["LocalValues", "local_values", "plain_conditions"]


@dataclass
class LocalValues:
    """u at a rank's local particles (own first, then halo) and what its gradient needs.

    Attributes
    ----------
    u : ndarray (n,)
        Values at every local particle.
    unknown : ndarray of bool (n_own,)
        Own particles whose value was solved for (interior and flux).
    """

    points: np.ndarray
    ids: np.ndarray
    u: np.ndarray
    fd: FluxData
    n_own: int
    unknown: np.ndarray
    degree: int | None
    neighbours: int | None

    @property
    def own(self) -> np.ndarray:
        return self.u[: self.n_own]

    def shift(self, value: float) -> None:
        """Add ``value`` to every solved-for value (the free constant of all-Neumann)."""
        self.u[~self.fd.known] += value

    def gradient(self) -> np.ndarray:
        """∇u at the own particles from the fit of the solution (flux neighbours by their
        condition): (n_own, d)."""
        if self.degree is None:
            raise ValueError("gradients need a least-squares scheme's fit (lsq4p, lsq, …); "
                             "this discretisation has none")
        return gradients(self.points, self.ids, self.u, self.fd, self.degree,
                         self.neighbours, at=np.arange(self.n_own))


def plain_conditions(lp, values: np.ndarray) -> FluxData:
    """The :class:`FluxData` of Δu = f with u = ``values`` at the boundary particles."""
    n = len(lp)
    kind = np.where(lp.boundary, 0, -1)
    data = np.full(n, np.nan)
    data[lp.boundary] = values
    return FluxData.from_conditions(kind, data, np.zeros(n), np.zeros(lp.points.shape))


def local_values(local, x, cond: ConditionRows | None, boundary_values, scheme
                 ) -> LocalValues:
    """u at every local particle from the solution vector ``x`` (collective: a halo
    update).

    Parameters
    ----------
    local : LocalParticles
        This rank's own and halo particles with their PETSc indices.
    x : petsc4py.PETSc.Vec
        The interior solution.
    cond : ConditionRows or None
        The conditions (None: every boundary particle takes ``boundary_values``).
    boundary_values : callable
        points → g, for a problem without conditions.
    scheme
        The discretisation (its fit's degree and neighbours give the gradients).
    """
    from sphpetsc.petsc.solver import gather_entries

    lp = local.particles
    n_own = local.n_own
    inner = ~lp.boundary
    u = np.zeros(len(lp))
    u[inner] = gather_entries(x, local.petsc_index[inner])
    if cond is None:
        fd = plain_conditions(lp, boundary_values(lp.points[lp.boundary]))
    else:
        fd = cond.fd
    u[fd.known] = fd.data[fd.known]
    if cond is not None and len(cond.flux.rows):
        fr = cond.flux
        off = (fr.cols >= 0) & (fr.cols != fr.rows[:, None])
        vals = np.where(off, fr.vals, 0.0)
        u[fr.rows] = fr.rhs - (vals * u[np.where(off, fr.cols, 0)]).sum(axis=1)
    degree = getattr(scheme, "degree", None)
    interp = getattr(scheme, "interpolation", None)
    neighbours = getattr(scheme, "neighbours", None)
    if interp is None or neighbours is None:
        degree = None
    return LocalValues(lp.points, lp.ids, u, fd, n_own, ~fd.known[:n_own], degree,
                       neighbours)
