"""Checks of a set of particles against its domain: finite coordinates, interior particles
strictly inside, boundary particles on ∂D, no duplicates; each problem one ``ValueError``
line naming the first offender."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from sphpetsc.geometry.protocol import Domain

__all__ = ["check_domain", "find_duplicates", "mean_spacing", "validate"]


def check_domain(domain) -> None:
    """Raise ``ValueError`` unless ``domain`` answers the :class:`Domain` protocol."""
    if not isinstance(domain, Domain):
        raise ValueError(
            f"domain must be a Domain (Rectangle, Disk, Annulus, Polygon, …), got "
            f"{type(domain).__name__}"
        )


def mean_spacing(domain, n: int) -> float:
    """The mean spacing dx = (|D|/n)^(1/d) of n particles in ``domain`` (d its ``dim``,
    default 2; sqrt(|D|/n) in 2D, as every 2D layout has computed it).

    Examples
    --------
    >>> from sphpetsc.geometry.shapes import UnitSquare
    >>> mean_spacing(UnitSquare(), 100)
    0.1
    """
    d = int(getattr(domain, "dim", 2))
    if d == 2:
        return float(np.sqrt(domain.area / n))
    return float((domain.area / n) ** (1.0 / d))


def _coords(p: np.ndarray) -> str:
    return ", ".join(f"{v:.6g}" for v in p)


def validate(domain: Domain, interior: np.ndarray, boundary: np.ndarray, spacing: float) -> None:
    """Raise ``ValueError`` naming the first problem with a set of particles.

    Parameters
    ----------
    domain : Domain
    interior, boundary : ndarray, shape (n, d) and (m, d)
    spacing : float
        The mean spacing dx: points closer than 1e-9·dx coincide, or lie on ∂D.
    """
    for name, pts in (("interior", interior), ("boundary", boundary)):
        if not np.all(np.isfinite(pts)):
            raise ValueError(f"{name} particles contain NaN or infinite coordinates")
    tol = 1e-9 * spacing
    d = domain.distance(interior) if len(interior) else np.empty(0)
    bad = np.flatnonzero(d <= tol)
    if bad.size:
        p = interior[bad[0]]
        where = "outside the domain" if d[bad[0]] < -tol else "on the boundary"
        raise ValueError(
            f"{bad.size} interior particle(s) lie {where}, e.g. ({_coords(p)}); "
            f"interior particles must be strictly inside the domain {domain!r} "
            f"(pass points on ∂D as boundary particles)"
        )
    if len(boundary):
        db = np.abs(domain.distance(boundary))
        bad = np.flatnonzero(db > tol)
        if bad.size:
            p = boundary[bad[0]]
            raise ValueError(
                f"{bad.size} boundary particle(s) are not on ∂D, e.g. ({_coords(p)})"
            )
    dup = find_duplicates(np.vstack([interior, boundary]), tol)
    if dup.size:
        p = np.vstack([interior, boundary])[dup[0, 0]]
        raise ValueError(
            f"{len(dup)} pair(s) of duplicate particles (closer than {tol:.3g}), e.g. at "
            f"({_coords(p)}); remove the duplicates"
        )


def find_duplicates(points: np.ndarray, tol: float) -> np.ndarray:
    """Index pairs (k, 2) of points closer than ``tol``."""
    if len(points) < 2:
        return np.empty((0, 2), dtype=np.int64)
    return cKDTree(points).query_pairs(tol, output_type="ndarray")
