"""The :class:`Solution` of a solve: this rank's values and the run's numbers, with the
one JSON summary :meth:`Solution.to_dict`."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable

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
    "flux_particles", "null_space", "null_space_iterations", "mismatch", "grad_error",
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
    values : LocalValues or None
        u on this rank's own and halo particles with their conditions (what
        :meth:`gradient` fits).
    exact_gradient : callable or None
        ∇u of the exact solution, points (m, d) → (m, d), if known.

    Notes
    -----
    ``u`` holds the solution at interior and Neumann/Robin particles (recovered from
    their rows) and the known values at Dirichlet ones; δ and the L2 error are over every
    unknown (interior and flux). When every part of ∂D is Neumann and c = 0, u is
    normalised to the exact solution's mean over the unknowns (zero mean without one).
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
    values: Any = field(default=None, repr=False)
    exact_gradient: Callable | None = field(default=None, repr=False)
    _grad: np.ndarray | None = field(default=None, repr=False)

    def gradient(self) -> np.ndarray:
        """∇u at every own particle, (n, d), from the scheme's fit of the solution (at a
        flux particle, the fit of its row, which honours its condition). Not collective.

        Raises
        ------
        ValueError
            For a discretisation without a least-squares fit (a baseline).
        """
        if self._grad is None:
            if self.values is None:
                raise ValueError("this solution carries no fit to take gradients from")
            self._grad = self.values.gradient()
        return self._grad

    def gradient_error(self) -> float | None:
        """max |∇u_h − ∇u| / max |∇u| over every own particle of every rank (collective),
        or None without the exact gradient; also stored as ``grad_error`` in
        :meth:`to_dict`."""
        from mpi4py import MPI

        if self.exact_gradient is None or self.values is None:
            return None
        ge = np.asarray(self.exact_gradient(self.particles.points), dtype=float)
        err = float(np.abs(self.gradient() - ge).max(initial=0.0))
        ref = float(np.abs(ge).max(initial=0.0))
        err = self.comm.allreduce(err, op=MPI.MAX)
        ref = self.comm.allreduce(ref, op=MPI.MAX)
        self.meta["grad_error"] = err / ref if ref > 0 else err
        return self.meta["grad_error"]

    @property
    def comm(self):
        """The particles' communicator (``COMM_SELF`` if they carry none)."""
        return comm_of(self.particles)

    @property
    def rank(self) -> int:
        return self.comm.Get_rank()

    def point_data(self, gradient: bool = True) -> dict:
        """Fields for the VTU output.

        Parameters
        ----------
        gradient : bool
            Write ``grad_u`` (and ``grad_error`` with the exact gradient), from the
            scheme's fit of the solution. Its per-particle fits are numpy: at 10^6
            particles on 2 ranks they take about 33 s of CPU, twice the KSP, so a caller
            that only needs u (the bench) passes False. The choice must be the same on
            every rank: the pieces of a ``.pvtu`` share one set of fields.
        """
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
        if self.values is not None:
            fd = self.values.fd
            n = len(p)
            kind = np.where(fd.flux[:n], 1, 0) + np.where(fd.alpha[:n] > 0, 1, 0)
            data["condition"] = np.where(fd.known[:n] | fd.flux[:n], kind, -1).astype(
                np.int8)
            if gradient and self.values.degree is not None:
                grad = self.gradient()
                data["grad_u"] = _three(grad)
                if self.exact_gradient is not None:
                    ge = np.asarray(self.exact_gradient(p.points), dtype=float)
                    data["grad_error"] = _three(grad - ge)
        return data

    def to_dict(self) -> dict:
        """The JSON summary, keys in the order of :data:`SUMMARY_KEYS`.

        ``poor_rows`` counts the rows whose diagonal is not positive or whose off-diagonal
        sum is large (:data:`~sphpetsc.discretisation.quality.POOR_ROW_RATIO`),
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
            **{k: m[k] for k in ("flux_particles", "null_space", "null_space_iterations",
                                 "mismatch", "grad_error") if k in m},
        }


def _three(v: np.ndarray) -> np.ndarray:
    """(n, d) vectors as (n, 3), zero beyond d (ParaView's glyphs want 3 components)."""
    out = np.zeros((len(v), 3))
    out[:, : v.shape[1]] = v
    return out
