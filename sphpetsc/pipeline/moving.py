"""Particles that moved (an ISPH step) for :meth:`sphpetsc.api.LinearSystem.update_positions`:
the new positions checked, the moved boundary particles' tags looked up again, and boxes
that cover the particles that left their rank's range along the curve, the previous
solution carried to the new positions as the next solve's initial guess, and the rule that
says when an AMG set-up of earlier positions is renewed."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from sphpetsc.particles.container import Particles

__all__ = ["GUESS_DEGREE", "GUESS_MODES", "GUESS_NEIGHBOURS", "GUESS_SKIN", "REUSE_RETRY",
           "STRAY_LIMIT", "GuessLists", "carried_guess", "cover_boxes", "initial_guess",
           "judge_reuse", "moved_points", "retag_moved_boundary", "setup_record"]

#: :meth:`~sphpetsc.api.LinearSystem.update_positions` partitions again when more than
#: this fraction of some rank's particles have left its key range along the curve.
STRAY_LIMIT = 0.05
#: After a first reuse of an AMG set-up that did not pay, this many updates set it up
#: afresh before a reuse is tried again (the motion may slow down).
REUSE_RETRY = 5
#: Degree of each particle's fit of the carried initial guess, by dimension: quartic in 2D
#: (docs/results/moving: its start needs 7-8 iterations at 10^5 particles and 0.1·dx a
#: step, where the quadratic's needed 13-14 and the cubic's 10), quadratic in 3D.
GUESS_DEGREE = {2: 4, 3: 2}
#: Nearest earlier positions (of this rank's unknowns) in each of those fits, by
#: dimension (4/3 and 2 times the fits' monomials).
GUESS_NEIGHBOURS = {2: 20, 3: 20}
#: The carried guess's neighbour lists are kept across updates (Verlet-style) until the
#: particles have moved, summed over the updates since the lists were found, more than this
#: many mean spacings: a guess's fit needs a neighbourhood, not the nearest. Measured on
#: 10^5 Halton particles moved 0.1 dx, sin(3x)cos(2y) + x³ carried: rms error 3.7e-13 on
#: the 20 nearest, 4.3e-13 on lists found 0.5 dx earlier, 7.9e-13 at 1 dx, 3.4e-12 at 2.
GUESS_SKIN = 0.5
#: ``initial_guess`` of :meth:`~sphpetsc.api.LinearSystem.update_positions`: True (the
#: same as ``"carried"``), ``"carried"``, ``"previous"`` or False.
GUESS_MODES = (True, False, "carried", "previous")


def setup_record(setup: float, iterations: int, solve: float, start: str) -> dict:
    """The yardstick of an AMG set-up for :func:`judge_reuse`: its set-up and solve
    seconds, its iterations and how that solve started (``start``)."""
    t = solve / max(iterations, 1)
    return {"iterations": iterations, "setup": setup, "per_iteration": t, "start": start,
            "total": setup + iterations * t, "solves": 1, "last": iterations * t,
            "growth": 0.0}


def judge_reuse(record: dict, iterations: int) -> tuple[bool, int]:
    """After a solve that reused the set-up of ``record`` (:func:`setup_record`, updated
    here) in ``iterations``: whether the next update sets up afresh, and how many updates
    after that do too.

    The set-up's cost is shared by the solves that reuse it, and each reuse costs more
    iterations than the last (the hierarchy ages), so it is renewed when the next reuse,
    predicted as this one plus its growth over the last, would cost more than the mean
    cost per solve of the set-up so far (its set-up and every solve with it): the renewal
    rule of a replacement problem. Costs are iterations at the set-up's solve time per
    iteration. A first reuse that cost more than the set-up's own solve and set-up
    together did not pay at all: :data:`REUSE_RETRY` updates set up afresh after it.

    Examples
    --------
    The iterations measured at 10^5 particles (docs/results/moving): 7 with a new set-up
    worth 6 iterations, then 10 and 14 reusing it. The second reuse would cost more than
    the mean, so the set-up is renewed after the first.

    >>> rec = setup_record(0.39, 7, 0.46, "carried")
    >>> judge_reuse(rec, 10)
    (True, 0)
    >>> judge_reuse(setup_record(0.39, 7, 0.46, "carried"), 7)
    (False, 0)
    >>> judge_reuse(setup_record(0.39, 7, 0.46, "carried"), 30)
    (True, 5)
    """
    t = record["per_iteration"]
    cost = iterations * t
    first = record["solves"] == 1
    record["total"] += cost
    record["solves"] += 1
    record["growth"] = max(cost - record["last"], 0.0)
    record["last"] = cost
    if cost + record["growth"] <= record["total"] / record["solves"]:
        return False, 0
    alone = record["setup"] + record["iterations"] * t  # a solve with a new set-up
    return True, REUSE_RETRY if first and cost > alone else 0


def moved_points(own: Particles, points) -> np.ndarray:
    """``points`` as new positions of ``own`` (C-contiguous float64, as the compiled
    kernels were compiled for), or a ValueError saying what is wrong with them."""
    try:
        pts = np.ascontiguousarray(points, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"points must be an array of shape {own.points.shape}, got "
                         f"{type(points).__name__}") from None
    if pts.shape != own.points.shape:
        raise ValueError(
            f"this rank holds {len(own)} particles in {own.dim}D but got points of shape "
            f"{pts.shape}; pass the new positions of system.particles in its order (the "
            "same particles: count, ids and boundary flags are the system's)")
    finite = np.isfinite(pts).all(axis=1)
    if not finite.all():
        i = int(np.flatnonzero(~finite)[0])
        raise ValueError(f"{np.count_nonzero(~finite)} position(s) are NaN or infinite, "
                         f"e.g. particle id {int(own.ids[i])}")
    domain, tol = own.domain, 1e-9 * own.spacing
    inner = ~own.boundary
    dist = domain.distance(pts[inner]) if inner.any() else np.zeros(0)
    out = np.flatnonzero(~(dist > tol))
    if len(out):
        i = int(np.flatnonzero(inner)[out[0]])
        where = "outside the domain" if dist[out[0]] < -tol else "on ∂D"
        raise ValueError(
            f"{len(out)} interior particle(s) moved {where}, e.g. id {int(own.ids[i])} to "
            f"({', '.join(f'{c:.6g}' for c in pts[i])}); interior particles must stay "
            f"strictly inside {domain!r}")
    moved_b = own.boundary & np.any(pts != own.points, axis=1)
    if moved_b.any():
        off = np.flatnonzero(moved_b)[np.abs(domain.distance(pts[moved_b])) > tol]
        if len(off):
            i = int(off[0])
            raise ValueError(f"{len(off)} boundary particle(s) moved off ∂D, e.g. id "
                             f"{int(own.ids[i])} to "
                             f"({', '.join(f'{c:.6g}' for c in pts[i])})")
    return pts


def retag_moved_boundary(own: Particles, moved: Particles) -> Particles:
    """``moved`` with the tags and normals of boundary particles that moved looked up again
    in the domain (those that stayed keep theirs, given or not)."""
    if moved.tags is None:
        return moved
    m = own.boundary & np.any(moved.points != own.points, axis=1)
    if not m.any():
        return moved
    sub = replace(moved.take(m), tags=None, corner_tags=None, normals=None).with_tags()
    tags, corner, normals = moved.tags.copy(), moved.corner_tags.copy(), moved.normals.copy()
    tags[m], corner[m], normals[m] = sub.tags, sub.corner_tags, sub.normals
    return replace(moved, tags=tags, corner_tags=corner, normals=normals)


def cover_boxes(points: np.ndarray, cell: float) -> np.ndarray:
    """A few boxes (k, 2d) whose union holds ``points``: the bounding box of the points in
    each grid cell of side ``cell``."""
    d = points.shape[1] if points.ndim == 2 else 2
    if len(points) == 0:
        return np.zeros((0, 2 * d))
    _, inv = np.unique(np.floor(points / cell).astype(np.int64), axis=0,
                       return_inverse=True)
    inv = inv.ravel()
    order = np.argsort(inv, kind="stable")
    starts = np.flatnonzero(np.r_[True, np.diff(inv[order]) != 0])
    p = points[order]
    return np.hstack([np.minimum.reduceat(p, starts, axis=0),
                      np.maximum.reduceat(p, starts, axis=0)])


class GuessLists:
    """The neighbour lists of :func:`carried_guess`, kept across updates while the
    particles have moved less than :data:`GUESS_SKIN` spacings since they were found.

    Attributes
    ----------
    lists : ndarray of int (m, k) or None
        Each unknown's k nearest at the positions they were found at (row indices).
    drift : float
        The largest move of one particle, summed over the updates since then.
    built : int
        How many times lists were found (a search).
    """

    def __init__(self) -> None:
        self.lists: np.ndarray | None = None
        self.drift = 0.0
        self.built = 0

    def current(self, old: np.ndarray, new: np.ndarray, k: int, spacing: float
                ) -> np.ndarray:
        """The lists for a move ``old`` → ``new`` (m, 2): the kept ones, or the k nearest
        of ``old`` found again (no lists yet, another count, or moved too far)."""
        from sphpetsc.neighbours.compiled import nearest_of_points

        step = float(np.sqrt(((new - old) ** 2).sum(axis=1)).max()) if len(old) else 0.0
        keep = (self.lists is not None and self.lists.shape == (len(old), k)
                and self.drift + step <= GUESS_SKIN * spacing)
        if not keep:
            self.lists = nearest_of_points(np.ascontiguousarray(old), np.arange(len(old)), k)
            self.drift = 0.0
            self.built += 1
        self.drift += step
        return self.lists


def carried_guess(old: np.ndarray, new: np.ndarray, u: np.ndarray,
                  k: int | None = None, lists: GuessLists | None = None,
                  spacing: float = 0.0) -> np.ndarray:
    """The solution ``u`` at positions ``old`` (m, d) carried to the moved positions ``new``
    (the same particles, in the same order): u_i + q_i(new_i) − q_i(old_i), with q_i the
    least-squares polynomial (degree :data:`GUESS_DEGREE`) of u on the k nearest old
    positions of particle i.

    The initial guess of a solve after a move: the field of the last solve at the new
    positions, to the fit's error (q's change over the step, O(|Δx| h^p)), where ``u``
    itself is the field at the old ones, off by Δx·∇u. Each rank fits its own unknowns only
    (one-sided fits at the rank's edges: a guess, not a row). In 2D the fits run compiled
    when numba imports: with ``lists`` (a :class:`GuessLists` kept by the caller, and the
    mean ``spacing``) on neighbour lists kept across updates, by the normal equations
    (:func:`sphpetsc.fit.carry.carry_changes`), else on the k nearest through
    :func:`sphpetsc.fit.compiled.particle_around` (QR); without numba through the numpy
    least squares (the same fits to rounding). Particles whose fit is not determined, and
    sets of fewer than k points, keep u.

    Parameters
    ----------
    old, new : ndarray (m, d)
        Positions before and after the move.
    u : ndarray (m,)
        The solution at ``old``.
    k : int, optional
        Neighbours per fit (default :data:`GUESS_NEIGHBOURS` of the dimension).
    lists : GuessLists, optional
        Neighbour lists kept between calls (2D, compiled).
    spacing : float
        The mean particle spacing (with ``lists``: their skin is
        :data:`GUESS_SKIN` of it).

    Returns
    -------
    ndarray (m,)

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> old = rng.random((400, 2))
    >>> new = old + 1e-3
    >>> f = lambda p: p[:, 0] ** 4 - p[:, 0] * p[:, 1] ** 2 + 3 * p[:, 1]
    >>> bool(np.abs(carried_guess(old, new, f(old)) - f(new)).max() < 1e-11)
    True
    """
    old = np.asarray(old, dtype=float)
    new = np.asarray(new, dtype=float)
    u = np.asarray(u, dtype=float)
    m, dim = old.shape
    degree = GUESS_DEGREE[dim]
    k = k or GUESS_NEIGHBOURS[dim]
    if m < k:
        return u.copy()
    undetermined = np.zeros(m, dtype=bool)
    if dim == 2 and _compiled() and lists is not None:
        from sphpetsc.fit.carry import carry_changes

        change = carry_changes(old, new, u, lists.current(old, new, k, spacing), degree)
    elif dim == 2 and _compiled():
        from sphpetsc.fit.compiled import particle_around
        from sphpetsc.fit.widening import NOT_DETERMINED, UNCOVERED
        from sphpetsc.neighbours.cells import build_cells

        cells = build_cells(old, np.arange(m), k)
        q = np.ascontiguousarray(np.stack([new, old], axis=1))  # (m, 2, 2)
        nb, c, _, code = particle_around(cells, degree, k, old, q)
        c = c.reshape(m, 2, k)
        nb = nb.reshape(m, 2, k)[:, 0]
        # a rank-deficient fit, or a query outside the fit's disk (a move longer than the
        # k-th distance; its coefficients are not written)
        undetermined = (code == NOT_DETERMINED) | (code == UNCOVERED)
        change = ((c[:, 0] - c[:, 1]) * u[nb]).sum(axis=1)
    else:
        from sphpetsc.fit.least_squares import fit, nearest_neighbours

        nb, _ = nearest_neighbours(old, old, k)
        fits = fit(old, old, nb, degree)
        # q_i at the new and the old position, as weights on u at the neighbours
        _, c = fits.value(np.stack([new, old], axis=1))  # (m, 2, k)
        undetermined = ~fits.determined
        change = ((c[:, 0] - c[:, 1]) * u[nb]).sum(axis=1)
    # an undetermined fit (its neighbours on a curve) or a non-finite change: u kept
    change[undetermined | ~np.isfinite(change)] = 0.0
    return u + change


def _compiled() -> bool:
    """Whether the least-squares rules run compiled here (numba imports, not forced off)."""
    from sphpetsc.fit.interpolation import pick_backend

    return pick_backend() == "numba"


def initial_guess(mode, old: np.ndarray, new: np.ndarray, rows: np.ndarray,
                  u: np.ndarray, lists: GuessLists | None = None,
                  spacing: float = 0.0) -> np.ndarray:
    """The initial guess of the solve after a move, in row order: the previous solution
    ``u`` (row order) carried to the new positions (``mode`` True or ``"carried"``,
    :func:`carried_guess`, on the kept ``lists`` if given) or as it was (``"previous"``).
    ``old``, ``new``: this rank's unknowns' positions, in particle order; ``rows``: their
    local rows."""
    if mode not in GUESS_MODES or mode is False:
        raise ValueError(f"initial_guess must be one of {GUESS_MODES[:1] + GUESS_MODES[2:]}"
                         f" (or False), got {mode!r}")
    if mode == "previous":
        return np.array(u, dtype=float)
    po, pn = np.empty_like(old), np.empty_like(new)
    po[rows], pn[rows] = old, new
    return carried_guess(po, pn, u, lists=lists, spacing=spacing)
