"""Particles in a 3D domain from a user's arrays (n, 3), checked, with tags and normals.

The checks give one ``ValueError`` line each: arrays that are not (n, 3) or not finite,
interior particles on or outside ∂D, boundary particles off ∂D (farther than a relative
1e-9 of the domain's size), and an empty interior.
"""

from __future__ import annotations

import numpy as np

from sphpetsc.particles.container import Particles

__all__ = ["check_in_domain3d", "from_arrays3d"]

_ON = 1e-9  # relative to the bounding box: a boundary particle this close to ∂D is on it


def _xyz(name: str, a) -> np.ndarray:
    p = np.asarray(a, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"{name} particles must be an array (n, 3) of x, y, z, got shape "
                         f"{p.shape}")
    if not np.all(np.isfinite(p)):
        raise ValueError(f"{name} particles have NaN or infinite coordinates (row "
                         f"{int(np.flatnonzero(~np.isfinite(p).all(axis=1))[0])})")
    return p


def _where(p: np.ndarray) -> str:
    return "(" + ", ".join(f"{v:.6g}" for v in p) + ")"


def check_in_domain3d(domain, interior, boundary=None) -> None:
    """Refuse interior particles that are not strictly inside ``domain`` and boundary
    particles that are not on its boundary (one line each, naming the first)."""
    lo, hi = np.array(domain.bounds[:3]), np.array(domain.bounds[3:])
    tol = _ON * float(np.max(hi - lo))
    d = domain.distance(interior)
    bad = np.flatnonzero(d <= 0.0)
    if len(bad):
        raise ValueError(f"{len(bad)} interior particle(s) lie on or outside the domain "
                         f"(first: {_where(interior[bad[0]])}, distance to ∂D "
                         f"{d[bad[0]]:.3g})")
    if boundary is not None and len(boundary):
        db = domain.distance(boundary)
        off = np.flatnonzero(np.abs(db) > tol)
        if len(off):
            raise ValueError(f"{len(off)} boundary particle(s) are not on ∂D (first: "
                             f"{_where(boundary[off[0]])}, {abs(db[off[0]]):.3g} from it)")


def from_arrays3d(domain, interior, boundary=None, spacing: float | None = None
                  ) -> Particles:
    """Particles from arrays of x, y, z, tagged by the domain.

    Parameters
    ----------
    domain
        A 3D domain (``dim == 3``).
    interior : array_like (n, 3)
        Strictly inside ``domain``.
    boundary : array_like (m, 3), optional
        On ∂D; default the domain's boundary sample at the spacing.
    spacing : float, optional
        dx; default (|D| / n)^{1/3}.

    Returns
    -------
    Particles
        Interior ids 0 … n − 1, boundary n … n + m − 1, layout ``user``, with tags,
        corner tags and normals from ``domain.boundary_info``.
    """
    if getattr(domain, "dim", None) != 3:
        raise ValueError(f"from_arrays3d needs a 3D domain, got {type(domain).__name__}")
    pi = _xyz("interior", interior)
    if not len(pi):
        raise ValueError("no interior particles")
    dx = float(spacing) if spacing is not None else float((domain.volume / len(pi)) ** (1 / 3))
    pb = (np.asarray(domain.boundary_points(dx), dtype=float) if boundary is None
          else _xyz("boundary", boundary))
    check_in_domain3d(domain, pi, pb)
    points = np.vstack([pi, pb])
    is_b = np.zeros(len(points), dtype=bool)
    is_b[len(pi):] = True
    info = domain.boundary_info(pb)
    tags = np.full(len(points), -1, dtype=np.int16)
    corner = np.full(len(points), -1, dtype=np.int16)
    normals = np.zeros_like(points)
    tags[is_b], corner[is_b], normals[is_b] = info.tags, info.corner_tags, info.normals
    return Particles(points, is_b, np.arange(len(points), dtype=np.int64), dx, len(pi),
                     len(pb), "user", domain, tags=tags, corner_tags=corner,
                     normals=normals, tag_names=tuple(domain.boundary_tags()))
