"""Values at quadrature points as combinations of particle values (METHOD.md eqs. 15–18):
the rules by name, and :func:`make_interpolator`.

Every rule answers in the shape of :class:`~sphpetsc.fit.protocol.Interpolation` and
meets the :class:`~sphpetsc.fit.protocol.Interpolator` protocol. Ties (equidistant
particles, cocircular Delaunay vertices, both common on a grid) are broken by global
particle id, never by storage order, so the answer does not depend on how particles are
distributed over ranks.

Rules
-----
``nearest3``
    The paper's rule: linear interpolation on the three nearest particles
    (:mod:`sphpetsc.fit.linear`).
``delaunay``
    The containing triangle of the Delaunay triangulation of all particles
    (:mod:`sphpetsc.fit.delaunay`).
``lsq``
    A least-squares polynomial of total degree ``DEGREES`` (1 to 7) fitted to the k
    nearest particles of each quadrature node, evaluated there (:mod:`sphpetsc.fit.per_node`); the
    paper's reading.
``lsqp``, ``lsqpa``
    One least-squares fit per particle to its k nearest, evaluated at all its quadrature
    points; ``lsqpa`` anchors it at the particle (:mod:`sphpetsc.fit.per_particle`).

The least-squares rules run through the compiled kernels (:mod:`sphpetsc.fit.compiled`, numba) when
they import, and through the numpy code otherwise; ``SPHPETSC_BACKEND=numpy`` (or
``make_interpolator(..., backend="numpy")``) forces the numpy path, the reference. Points
in 3D take the numpy search; the rule ``lsqp`` there (the 3D presets') has its fits and row
sums compiled (:class:`~sphpetsc.fit.compiled.CompiledRowSums`), ``lsq``/``lsqpa`` are numpy.
"""

from __future__ import annotations

import os

import numpy as np

from sphpetsc.fit.constants import LEBESGUE_ROUNDS, QR_FROM
from sphpetsc.fit.delaunay import DelaunayInterpolator
from sphpetsc.fit.linear import Nearest3Interpolator, barycentric
from sphpetsc.fit.monomials import n_monomials
from sphpetsc.fit.node_fits import FITS
from sphpetsc.fit.per_node import DEGREES, LeastSquaresInterpolator
from sphpetsc.fit.per_particle import PerParticleLeastSquares
from sphpetsc.fit.protocol import Interpolation, Interpolator, grouped_queries

__all__ = [
    "BACKENDS",
    "DEGREES",
    "FITS",
    "INTERPOLATIONS",
    "LEAST_SQUARES",
    "LEBESGUE_ROUNDS",
    "DelaunayInterpolator",
    "Interpolation",
    "Interpolator",
    "LeastSquaresInterpolator",
    "Nearest3Interpolator",
    "PerParticleLeastSquares",
    "barycentric",
    "grouped_queries",
    "make_interpolator",
    "n_monomials",
    "pick_backend",
]

INTERPOLATIONS = ("nearest3", "delaunay", "lsq", "lsqp", "lsqpa")
#: The least-squares rules: they take ``degree`` and ``neighbours``.
LEAST_SQUARES = ("lsq", "lsqp", "lsqpa")
#: Implementations of the least-squares rules: ``numba`` (compiled, :mod:`sphpetsc.fit.compiled`),
#: ``numpy`` (vectorised, the reference), ``auto`` (numba when it imports). The default is
#: the environment variable ``SPHPETSC_BACKEND`` (its older name ``SPHPETSC_KERNEL`` is
#: still read: "kernel" is the SPH weight's name), else ``auto``.
BACKENDS = ("auto", "numba", "numpy")
#: The environment variables naming the backend, the first set wins.
BACKEND_VARIABLES = ("SPHPETSC_BACKEND", "SPHPETSC_KERNEL")


def _backend_from_environment() -> tuple[str, str]:
    """(the value, the variable it came from) of the first of :data:`BACKEND_VARIABLES`
    set, else ``("auto", "SPHPETSC_BACKEND")``."""
    for var in BACKEND_VARIABLES:
        if os.environ.get(var):
            return os.environ[var], var
    return "auto", BACKEND_VARIABLES[0]


def pick_backend(choice: str | None = None) -> str:
    """``numba`` or ``numpy``: the implementation of the least-squares rules that
    ``choice`` (one of :data:`BACKENDS`; default the environment variable
    ``SPHPETSC_BACKEND``, else ``auto``) picks on this machine."""
    pick, var = _backend_from_environment() if choice is None else (choice, "backend")
    if pick not in BACKENDS:
        src = var
        raise ValueError(f"{src} must be one of {list(BACKENDS)}, got {pick!r}")
    if pick == "numpy":
        return "numpy"
    try:
        from sphpetsc.fit import compiled  # noqa: F401
    except (ImportError, RuntimeError, OSError) as err:  # no numba, or it cannot cache
        if pick == "numba":
            raise ValueError("the numba backend was asked for (backend or SPHPETSC_BACKEND "
                             f"'numba') but sphpetsc.fit.compiled does not import ({err}); "
                             "install numba or use 'numpy'") from None
        return "numpy"
    return "numba"


def make_interpolator(name: str, points: np.ndarray, ids: np.ndarray, spacing: float,
                      degree: int = 3, neighbours: int = 20, workers: int = 1,
                      bounds: tuple[float, float, float, float] | None = None,
                      fit: str | None = None, backend: str | None = None,
                      lebesgue: float = np.inf) -> Interpolator:
    """The interpolator called ``name`` over source particles ``points`` with global ``ids``.

    ``bounds``, a box containing every particle (the domain's), tightens the reported reach
    of ``delaunay``. ``fit`` (``lsq`` only; one of :data:`FITS`) overrides the default
    recipe of the degree (Cholesky below degree 5, QR from it); an override that is not the
    default is served by the numpy path. ``backend`` (one of :data:`BACKENDS`; default the
    environment variable ``SPHPETSC_BACKEND``, else ``auto``) picks the implementation of
    the least-squares rules: the compiled kernel (numba, one thread; ``workers`` is then
    unused) or the numpy reference. Both give the same rows to rounding. ``lebesgue``: the
    bound on a fit's Lebesgue constant above which a centre (``lsqp``/``lsqpa``) or a
    node (``lsq``, where it widens) is refitted to more neighbours
    (:data:`LEBESGUE_ROUNDS`; default none).
    """
    if name == "nearest3":
        return Nearest3Interpolator(points, ids, workers)
    if name == "delaunay":
        return DelaunayInterpolator(points, ids, spacing, workers, bounds)
    if name not in LEAST_SQUARES:
        raise ValueError(f"interpolation must be one of {list(INTERPOLATIONS)}, got {name!r}")
    use = pick_backend(backend)
    dim = np.shape(points)[1]
    if dim != 2:  # the compiled search is 2D: 3D takes the numpy rule, its row sums
        if (use == "numba" and name == "lsqp" and fit in (None, "qr")  # compiled
                and isinstance(degree, (int, np.integer)) and degree in DEGREES):
            from sphpetsc.fit import compiled

            return compiled.CompiledRowSums(points, ids, degree, neighbours, workers,
                                            lebesgue=lebesgue)
        use = "numpy"
    default_fit = "qr" if degree >= QR_FROM else "cholesky"
    if name == "lsq" and fit is not None and fit != default_fit:
        use = "numpy"
    if name != "lsq" and fit not in (None, "qr"):
        raise ValueError(f"{name} fits by QR only, got fit={fit!r}")
    per_particle = {} if name == "lsq" else {"anchor": name == "lsqpa", "lebesgue": lebesgue}
    if use == "numba" and isinstance(degree, (int, np.integer)) and degree in DEGREES:
        from sphpetsc.fit import compiled

        if name == "lsq":
            return compiled.CompiledLeastSquares(points, ids, degree, neighbours,
                                                 lebesgue=lebesgue)
        return compiled.CompiledPerParticle(points, ids, degree, neighbours, **per_particle)
    if name == "lsq":
        return LeastSquaresInterpolator(points, ids, degree, neighbours, workers, fit=fit,
                                        lebesgue=lebesgue)
    return PerParticleLeastSquares(points, ids, degree, neighbours, workers, **per_particle)
