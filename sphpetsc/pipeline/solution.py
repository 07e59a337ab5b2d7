"""The :class:`Solution` of a solve: this rank's values and the run's numbers, with the
one JSON summary :meth:`Solution.to_dict`."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sphpetsc.particles.container import Particles
from sphpetsc.pipeline.checks import comm_of

__all__ = ["SUMMARY_KEYS", "Solution"]

#: The keys of :meth:`Solution.to_dict`, in order: those of version 0.1 (old scripts read
#: them), then the row quality and the solver's fallback.
SUMMARY_KEYS = (
    "interior_particles", "boundary_particles", "ranks", "layout", "spacing", "solution",
    "scheme", "scheme_parameters", "delta", "l2_error", "ksp_type", "pc_type", "iterations",
    "residual_norm", "relative_residual", "converged_reason", "nonzeros", "mallocs",
    "halo_radius_spacings", "halo_particles", "times", "wall_time", "peak_rss_mb",
    "poor_rows", "worst_rows", "solver_fallback",
)


@dataclass
class Solution:
    """A solved problem, distributed: this rank's own particles and values, and the numbers
    of the solve (the same on every rank).

    Attributes
    ----------
    particles : Particles
        Own particles of this rank (interior and boundary), in curve order.
    u : ndarray
        Values at own particles: the solution at interior ones, g at boundary ones.
    exact : ndarray or None
        The exact solution at own particles, if the problem knows it.
    f, h : ndarray
        f(x_i) and the smoothing length h_i (0 at boundary particles).
    petsc_index : ndarray
        PETSc row of each own interior particle (−1 at boundary particles).
    delta, l2_error : float or None
        δ (max-norm relative error) and the discrete L2 error over all interior particles.
    iterations : int
    converged_reason : str
        PETSc's ``KSPConvergedReason`` name.
    residual_norm : float
        The KSP's final residual norm (true residual: right preconditioning).
    times : dict
        Stage → seconds (maximum over ranks): the assembly's, and this solve's pc setup and
        solve.
    peak_rss_mb : list of float
        Peak resident memory of every rank, MiB.
    meta : dict
        Every other number of the run (counts, scheme, solver, matrix, halo, row quality,
        updates); the summary :meth:`to_dict` holds the ones a report needs.
    """

    particles: Particles
    u: np.ndarray
    exact: np.ndarray | None
    f: np.ndarray
    h: np.ndarray
    petsc_index: np.ndarray
    delta: float | None = None
    l2_error: float | None = None
    iterations: int = 0
    converged_reason: str = ""
    residual_norm: float = 0.0
    times: dict = field(default_factory=dict)
    peak_rss_mb: list = field(default_factory=list)
    meta: dict = field(default_factory=dict)

    @property
    def comm(self):
        """The particles' communicator (``COMM_SELF`` if they carry none)."""
        return comm_of(self.particles)

    @property
    def rank(self) -> int:
        return self.comm.Get_rank()

    def point_data(self) -> dict:
        """Fields for the VTU output."""
        p = self.particles
        data = {
            "u": self.u,
            "f": self.f,
            "h": self.h,
            "rank": np.full(len(p), self.rank, dtype=np.int32),
            "id": p.ids.astype(np.int64),
            "boundary": p.boundary.astype(np.uint8),
        }
        if self.exact is not None:
            data["u_exact"] = self.exact
            data["error"] = self.u - self.exact
        return data

    def to_dict(self) -> dict:
        """The JSON summary, keys in the order of :data:`SUMMARY_KEYS`.

        ``poor_rows`` counts the rows whose diagonal is not positive or whose off-diagonal
        sum is large (:data:`~sphpetsc.discretisation.stencil.POOR_ROW_RATIO`),
        ``worst_rows`` names the worst few, and ``solver_fallback`` says which direct
        solve replaced a failed Krylov solve (None: none did).
        """
        m = self.meta
        head = {k: m[k] for k in ("interior_particles", "boundary_particles", "ranks",
                                  "layout", "spacing", "solution", "scheme",
                                  "scheme_parameters") if k in m}
        return {
            **head,
            "delta": self.delta,
            "l2_error": self.l2_error,
            "ksp_type": m.get("ksp_type"),
            "pc_type": m.get("pc_type"),
            "iterations": self.iterations,
            "residual_norm": self.residual_norm,
            "relative_residual": m.get("relative_residual"),
            "converged_reason": self.converged_reason,
            **{k: m[k] for k in ("nonzeros", "mallocs", "halo_radius_spacings",
                                 "halo_particles") if k in m},
            "times": dict(self.times),
            "wall_time": m.get("wall_time"),
            "peak_rss_mb": list(self.peak_rss_mb),
            "poor_rows": m.get("poor_rows"),
            "worst_rows": m.get("worst_rows"),
            "solver_fallback": m.get("solver_fallback"),
        }
