"""Smoothing lengths h_i: the global h = κ·dx or a local one, then the near-boundary rule.

``global`` (the paper's, the default)
    h = κ·dx for every particle, dx the mean spacing sqrt(|D|/N).
``local`` (ours)
    h_i = κ·s_i with s_i a local spacing from the particle's k = :data:`LOCAL_NEIGHBOURS`
    nearest neighbours, s_i = (V_i / k)^(1/d), V_i the part inside D of the ball of radius
    r_k (the k-th neighbour distance), the ball cut by the tangent line (plane) at
    distance dist(x_i, ∂D), so a particle next to ∂D is not taken for a sparse one. The
    raw s_i are then averaged :data:`LOCAL_PASSES` times over the same neighbours with the
    weight (1 − d²/r_k²)², so neighbouring h differ little. Why and when it pays (graded
    particles, against the global h): docs/results/graded/graded.md and
    docs/results/stencil/stencil.md.

``banded`` (ours, for any particle set)
    The global h wherever the local spacing s_i is within a factor :data:`BAND` of dx
    (1/BAND ≤ s_i/dx ≤ BAND), and the local h moved by that factor outside it:
    h_i = h·(s_i/dx)·BAND below the band, h·(s_i/dx)/BAND above it, so h_i is continuous
    in s_i. Halton, grid and jitter particles lie inside the band (s_i/dx from 0.83 to
    1.07 at 2,000 to 200,000 particles), so their rows are those of the global rule bit
    for bit, while clustered and graded particles (s_i/dx from 0.22 to 2.2) get a local
    h where their spacing departs from the mean
    (docs/results/particle_sets/particle_sets.md).

On top of any of them, the near-boundary rule of the scheme (:data:`NEAR_BOUNDARY`), today
the paper's shrink h_i = min(h_i, dist(x_i, ∂D)/ρ_max).

Rank invariance of the local rule: a row's h_i depends on the particles within a radius
R_i that is tracked exactly (R⁰_i = r_k(i), Rᵖ_i = max(Rᵖ⁻¹_i, max_j d_ij + Rᵖ⁻¹_j)), and
is returned as a *reach*: a holder of every particle within R_i of x_i computes the same
h_i as a holder of all particles. Neighbours tied at the distance r_k get weight exactly
0, and the weighted sums run over the neighbours in global-id order, so the value does
not depend on storage order either. Points are (n, d), d = 2 or 3.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from sphpetsc.fit.interpolation import pick_backend
from sphpetsc.geometry.protocol import Domain

__all__ = [
    "BAND",
    "FLOOR",
    "LOCAL_NEIGHBOURS",
    "LOCAL_NEIGHBOURS_3D",
    "LOCAL_PASSES",
    "NEAR_BOUNDARY",
    "OUTSIDE_NODES",
    "SMOOTHING",
    "banded_factor",
    "floored_lengths",
    "local_spacing",
    "row_smoothing_lengths",
    "smoothing_lengths",
]

#: The smoothing-length rules a :class:`~sphpetsc.discretisation.schemes.Scheme` may name.
SMOOTHING = ("global", "local", "banded")
#: ``banded``: the factor around the mean spacing within which h stays the global one.
BAND = 1.25
#: Neighbours of the local spacing estimate (a grid gives s = 0.99 dx with 16: the 16th
#: neighbour is at √5 dx, π·5/16 = 0.98).
LOCAL_NEIGHBOURS = 16
#: The same in 3D (a cubic lattice of step dx gives s ≈ dx with 32).
LOCAL_NEIGHBOURS_3D = 32
#: Averaging passes over the neighbours.
LOCAL_PASSES = 3


def smoothing_lengths(points: np.ndarray, domain: Domain, h, rho_max: float) -> np.ndarray:
    """The paper's shrink rule: h_i = min(h_i, dist(x_i, ∂D) / ρ_max) (``h`` scalar or per
    point)."""
    return np.minimum(h, domain.distance(points) / rho_max)


#: The ``floor`` rule never shrinks h_i below this fraction of the particle's unshrunk h.
FLOOR = 0.5


def floored_lengths(points: np.ndarray, domain: Domain, h, rho_max: float) -> np.ndarray:
    """The shrink rule with a floor: h_i = min(h_i, max(dist(x_i, ∂D)/ρ_max, FLOOR·h_i)).

    Quadrature points of a particle closer than FLOOR·h_i·ρ_max to ∂D then lie outside D
    (at most that far); the least-squares fit, which includes the boundary particles and
    their known values, extends u there. Why: with the plain shrink a particle at distance
    ε from ∂D gets h_i = ε/ρ_max, and its row divides the fit error by h_i² (→ ∞).
    """
    return np.minimum(h, np.maximum(domain.distance(points) / rho_max, FLOOR * h))


#: Near-boundary rules by ``Scheme.boundary``: (points, domain, h, ρ_max) → h_i per point.
NEAR_BOUNDARY = {"shrink": smoothing_lengths, "floor": floored_lengths}
#: The rules whose quadrature points may lie outside D (they need a fit that extends u).
OUTSIDE_NODES = ("floor",)


def _spacing_inside(r: np.ndarray, d: np.ndarray, k: int, dim: int) -> np.ndarray:
    """(V / k)^(1/dim), V the part of the ball of radius r whose centre is d ≥ 0 from a
    straight (plane) boundary that lies on the inner side."""
    d = np.clip(d, 0.0, None)
    if dim == 2:
        t = np.clip(d / r, 0.0, 1.0)
        cap = r**2 * np.arccos(t) - d * np.sqrt(np.clip(r**2 - d**2, 0.0, None))
        return np.sqrt((np.pi * r**2 - cap) / k)
    if dim != 3:
        raise ValueError(f"local smoothing length: points in 2 or 3 dimensions, got {dim}")
    cap = np.clip(r - d, 0.0, 2 * r)  # height of the part of the ball beyond ∂D
    return np.cbrt((4.0 / 3.0 * np.pi * r**3 - np.pi * cap**2 * (3 * r - cap) / 3.0) / k)


def _nearest(points: np.ndarray, ids: np.ndarray, k: int, workers: int,
             compiled: bool) -> np.ndarray:
    """The k nearest of every point (itself included): the compiled cell search in 2D
    (``compiled``; by (d², id)), else the KD-tree. Which of the particles tied at the k-th
    distance comes back may differ; their weight is 0."""
    if points.shape[1] == 2 and compiled:
        from sphpetsc.neighbours.compiled import nearest_of_points

        return nearest_of_points(points, ids, k)
    return np.ascontiguousarray(cKDTree(points).query(points, k=k, workers=workers)[1],
                                dtype=np.int64)


def _numpy_spacing(points: np.ndarray, ids: np.ndarray, nb: np.ndarray, dist: np.ndarray,
                   k: int, passes: int) -> tuple[np.ndarray, np.ndarray]:
    """:func:`local_spacing` from the neighbour lists ``nb`` in numpy (the reference of
    :mod:`sphpetsc.discretisation.compiled_smoothing`, and the path without numba)."""
    n = len(points)
    d2 = ((points[nb] - points[:, None, :]) ** 2).sum(axis=2)  # (n, k+1), self included
    r2 = d2.max(axis=1)
    r = np.sqrt(r2)
    s = _spacing_inside(r, dist, k, points.shape[1])
    w = np.clip(1.0 - d2 / r2[:, None], 0.0, None) ** 2
    # sum in global-id order, the zero weights (ties at r_k) last: order-independent
    key = np.where(w > 0, ids[nb], np.iinfo(np.int64).max)
    order = np.argsort(key, axis=1, kind="stable")
    nb = np.take_along_axis(nb, order, axis=1)
    w = np.take_along_axis(w, order, axis=1)
    dn = np.sqrt(np.take_along_axis(d2, order, axis=1))
    wsum = np.zeros(n)
    for c in range(k + 1):
        wsum += w[:, c]
    reach = r.copy()
    for _ in range(passes):
        acc = np.zeros(n)
        for c in range(k + 1):
            acc += w[:, c] * s[nb[:, c]]
        s = acc / wsum
        reach = np.maximum(reach, (dn + reach[nb]).max(axis=1))
    return s, reach


def local_spacing(points: np.ndarray, ids: np.ndarray, domain: Domain,
                  k: int | None = None, passes: int = LOCAL_PASSES,
                  workers: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """The smoothed local spacing s_i of every point, and the radius R_i it depends on.

    Parameters
    ----------
    points : ndarray (n, d)
        All particles (interior and boundary; on a rank: its own and its halo); d = 2, 3.
    ids : ndarray (n,)
        Global ids (fix the order of the sums).
    domain : Domain
    k, passes : int
        Neighbours of the estimate (default :data:`LOCAL_NEIGHBOURS` in 2D,
        :data:`LOCAL_NEIGHBOURS_3D` in 3D) and averaging passes.
    workers : int
        Threads of the KD-tree query.

    Returns
    -------
    s, reach : ndarray (n,)
        s_i is exact (equal to the value from the whole particle set) wherever every
        particle within reach_i of x_i is present.
    """
    points = np.ascontiguousarray(points, dtype=float)
    n = len(points)
    if k is None:
        k = LOCAL_NEIGHBOURS if points.shape[1] == 2 else LOCAL_NEIGHBOURS_3D
    if n <= k:
        raise ValueError(f"local smoothing length: {n} particles, need more than {k} "
                         "(use smoothing='global' for so few particles)")
    compiled = pick_backend() == "numba"
    nb = _nearest(points, ids, k + 1, workers, compiled)  # (n, k+1), self included
    dist = np.abs(domain.distance(points))
    if not compiled:
        return _numpy_spacing(points, ids, nb, dist, k, passes)
    from sphpetsc.discretisation.compiled_smoothing import neighbour_weights, smoothing_passes

    # the same values as the numpy reference, without its (n, k+1) temporaries
    w, r2 = np.empty(nb.shape), np.empty(n)
    neighbour_weights(points, nb, np.ascontiguousarray(ids, dtype=np.int64), w, r2)
    r = np.sqrt(r2)
    s = _spacing_inside(r, dist, k, points.shape[1])
    reach = r.copy()
    smoothing_passes(points, nb, w, s, reach, int(passes))
    return s, reach


def banded_factor(t: np.ndarray) -> np.ndarray:
    """h_i / h of the ``banded`` rule at t = s_i / dx: 1 for 1/BAND ≤ t ≤ BAND, t·BAND
    below, t/BAND above (module doc)."""
    t = np.asarray(t, dtype=float)
    return np.where(t < 1.0 / BAND, t * BAND, np.where(t > BAND, t / BAND, 1.0))


def row_smoothing_lengths(points: np.ndarray, ids: np.ndarray, rows: np.ndarray,
                          domain: Domain, rule: str, boundary_rule: str, h: float,
                          kappa: float, rho_max: float,
                          workers: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """h_i of the rows ``rows`` and the radius each depends on (0 for the global rule).

    ``rule`` is ``global`` (h_i = h), ``local`` (h_i = κ·s_i, :func:`local_spacing`) or
    ``banded`` (h_i = h·:func:`banded_factor` (κ·s_i/h)), then the near-boundary rule
    ``boundary_rule`` of :data:`NEAR_BOUNDARY` on top.
    """
    if rule not in SMOOTHING:
        raise ValueError(f"smoothing must be one of {list(SMOOTHING)}, got {rule!r}")
    rows = np.asarray(rows, dtype=np.int64)
    if rule == "global":
        hr: np.ndarray | float = h
        reach = np.zeros(len(rows))
    else:
        s_rows, reach = _rows_spacing(points, ids, rows, domain, workers)
        hr = kappa * s_rows
        if rule == "banded":
            hr = h * banded_factor(hr / h)
    return NEAR_BOUNDARY[boundary_rule](points[rows], domain, hr, rho_max), reach


#: Rows fewer than this share of the points (the few rows a grown halo builds again) get
#: their local spacing from the points near them only (:func:`_rows_spacing`).
SUBSET_SHARE = 0.25


def _rows_spacing(points: np.ndarray, ids: np.ndarray, rows: np.ndarray, domain: Domain,
                  workers: int) -> tuple[np.ndarray, np.ndarray]:
    """:func:`local_spacing`'s s and reach at ``rows``, the same values as from all of
    ``points``; for few rows computed on the points within a radius D_i of each row.

    Exact by the reach: s_i and R_i depend only on the particles within R_i of x_i, so a
    subset holding every point within D_i of x_i gives the whole set's values wherever
    R_i ≤ D_i. D_i starts at 10 times the row's k-th neighbour distance r_k (R_i is
    (2·passes + 1) r_k for evenly spread neighbours, up to 9 r_k measured in clumps) and
    grows where R_i did not fit, to the larger of 1.5 D_i and the R_i found on the subset;
    past :data:`SUBSET_SHARE` of the points the whole set is used.
    """
    n = len(points)
    if 0 < len(rows) <= SUBSET_SHARE * n:
        tree = cKDTree(points)
        k = LOCAL_NEIGHBOURS if points.shape[1] == 2 else LOCAL_NEIGHBOURS_3D
        radius = 10.0 * tree.query(points[rows], k=k + 1, workers=workers)[0][:, -1]
        while True:
            balls = tree.query_ball_point(points[rows], radius, workers=workers,
                                          return_sorted=False)
            subset = np.unique(np.concatenate([np.asarray(b, dtype=np.int64)
                                               for b in balls]))
            if len(subset) > SUBSET_SHARE * n:
                break  # the whole set, below
            s, reach = local_spacing(points[subset], ids[subset], domain, workers=workers)
            at = np.searchsorted(subset, rows)  # every row is in its own ball
            short = reach[at] > radius
            if not short.any():
                return s[at], reach[at]
            radius = np.where(short, np.maximum(1.5 * radius, reach[at]), radius)
    s, reach = local_spacing(points, ids, domain, workers=workers)
    return s[rows], reach[rows]
