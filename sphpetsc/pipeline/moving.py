"""Particles that moved (an ISPH step) for :meth:`sphpetsc.api.LinearSystem.update_positions`:
the new positions checked, the moved boundary particles' tags looked up again, and boxes
that cover the particles that left their rank's range along the curve, and the previous
solution carried to the new positions as the next solve's initial guess."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from sphpetsc.particles.container import Particles

__all__ = ["GUESS_MODES", "GUESS_NEIGHBOURS", "REUSE_RETRY", "STRAY_LIMIT",
           "carried_guess", "cover_boxes", "initial_guess", "moved_points",
           "retag_moved_boundary"]

#: :meth:`~sphpetsc.api.LinearSystem.update_positions` partitions again when more than
#: this fraction of some rank's particles have left its key range along the curve.
STRAY_LIMIT = 0.05
#: After a first reuse of an AMG set-up that did not pay, this many updates set it up
#: afresh before a reuse is tried again (the motion may slow down).
REUSE_RETRY = 5
#: Nearest earlier positions (of this rank's unknowns) in each particle's quadratic fit of
#: the carried initial guess (2D; 3D takes twice as many as the fit has monomials).
GUESS_NEIGHBOURS = 12
#: ``initial_guess`` of :meth:`~sphpetsc.api.LinearSystem.update_positions`: True (the
#: same as ``"carried"``), ``"carried"``, ``"previous"`` or False.
GUESS_MODES = (True, False, "carried", "previous")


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


def carried_guess(old: np.ndarray, new: np.ndarray, u: np.ndarray,
                  k: int | None = None) -> np.ndarray:
    """The solution ``u`` at positions ``old`` (m, d) carried to the moved positions ``new``
    (the same particles, in the same order): u_i + q_i(new_i) − q_i(old_i), with q_i the
    least-squares quadratic of u on the k nearest old positions of particle i.

    The initial guess of a solve after a move: the field of the last solve at the new
    positions, to the fit's error (q's change over the step, O(|Δx| h²)), where ``u`` itself
    is the field at the old ones, off by Δx·∇u. Each rank fits its own unknowns only (one-
    sided fits at the rank's edges: a guess, not a row). Particles whose fit is singular,
    and sets of fewer than twice the monomials, keep u.

    Parameters
    ----------
    old, new : ndarray (m, d)
        Positions before and after the move.
    u : ndarray (m,)
        The solution at ``old``.
    k : int, optional
        Neighbours per fit (default :data:`GUESS_NEIGHBOURS` in 2D, twice the monomials
        in 3D).

    Returns
    -------
    ndarray (m,)

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> old = rng.random((400, 2))
    >>> new = old + 1e-3
    >>> f = lambda p: p[:, 0] ** 2 + 3 * p[:, 1]
    >>> bool(np.abs(carried_guess(old, new, f(old)) - f(new)).max() < 1e-12)
    True
    """
    from sphpetsc.fit.least_squares import fit, nearest_neighbours

    old = np.asarray(old, dtype=float)
    new = np.asarray(new, dtype=float)
    u = np.asarray(u, dtype=float)
    m, dim = old.shape
    n_mono = 1 + dim + dim * (dim + 1) // 2
    k = k or (GUESS_NEIGHBOURS if dim == 2 else 2 * n_mono)
    k = min(k, m)
    if k < 2 * n_mono:
        return u.copy()
    nb, _ = nearest_neighbours(old, old, k)
    fits = fit(old, old, nb, 2)
    # q_i at the new and the old position, as weights on u at the neighbours
    _, c = fits.value(np.stack([new, old], axis=1))  # (m, 2, k)
    change = ((c[:, 0] - c[:, 1]) * u[nb]).sum(axis=1)
    # an undetermined fit (its neighbours on a conic) or a non-finite change: u kept
    change[~fits.determined | ~np.isfinite(change)] = 0.0
    return u + change


def initial_guess(mode, old: np.ndarray, new: np.ndarray, rows: np.ndarray,
                  u: np.ndarray) -> np.ndarray:
    """The initial guess of the solve after a move, in row order: the previous solution
    ``u`` (row order) carried to the new positions (``mode`` True or ``"carried"``,
    :func:`carried_guess`) or as it was (``"previous"``). ``old``, ``new``: this rank's
    unknowns' positions, in particle order; ``rows``: their local rows."""
    if mode not in GUESS_MODES or mode is False:
        raise ValueError(f"initial_guess must be one of {GUESS_MODES[:1] + GUESS_MODES[2:]}"
                         f" (or False), got {mode!r}")
    if mode == "previous":
        return np.array(u, dtype=float)
    po, pn = np.empty_like(old), np.empty_like(new)
    po[rows], pn[rows] = old, new
    return carried_guess(po, pn, u)
