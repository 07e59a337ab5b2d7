"""Particles that moved (an ISPH step) for :meth:`sphpetsc.api.LinearSystem.update_positions`:
the new positions checked, the moved boundary particles' tags looked up again, and boxes
that cover the particles that left their rank's range along the curve."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from sphpetsc.particles.container import Particles

__all__ = ["REUSE_RETRY", "STRAY_LIMIT", "cover_boxes", "moved_points",
           "retag_moved_boundary"]

#: :meth:`~sphpetsc.api.LinearSystem.update_positions` partitions again when more than
#: this fraction of some rank's particles have left its key range along the curve.
STRAY_LIMIT = 0.05
#: After a first reuse of an AMG set-up that did not pay, this many updates set it up
#: afresh before a reuse is tried again (the motion may slow down).
REUSE_RETRY = 5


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
