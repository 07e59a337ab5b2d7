"""Boundary tags and outward normals of a set of particles, from their domain: its
``boundary_info`` (with the corner rule), or a 3D solid's ``boundary_sample``."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from sphpetsc.geometry.protocol import BoundaryInfo, boundary_info, boundary_tags

__all__ = ["can_tag", "tag_arrays"]


def can_tag(domain) -> bool:
    """Whether boundary particles in ``domain`` can be given tags and normals: it has
    ``boundary_info``, or a ``boundary_sample`` to look them up in, or one tag only."""
    return (callable(getattr(domain, "boundary_info", None))
            or callable(getattr(domain, "boundary_sample", None))
            or len(boundary_tags(domain)) == 1)


def _sample_info(domain, points: np.ndarray, spacing: float | None):
    """Tags and normals of boundary particles looked up in the domain's own
    ``boundary_sample(spacing)`` (the 3D solids' form: points, normals, tag → indices)."""
    if spacing is None:
        raise ValueError(f"tagging boundary particles of a {type(domain).__name__} needs "
                         "their spacing")
    sample = domain.boundary_sample(spacing)
    sp = np.asarray(sample.points, dtype=float)
    ids = np.full(len(sp), -1, dtype=np.int16)
    for k, name in enumerate(boundary_tags(domain)):
        ids[np.asarray(sample.tags.get(name, []), dtype=np.int64)] = k
    dist, near = cKDTree(sp).query(points) if len(sp) else (np.full(len(points), np.inf),
                                                             np.zeros(len(points), int))
    bad = dist > 1e-9 * spacing
    if np.any(bad):
        p = points[np.flatnonzero(bad)[0]]
        raise ValueError(f"{int(bad.sum())} boundary particle(s) are not points of the "
                         f"domain's boundary sample (first: ({', '.join(f'{v:.6g}' for v in p)}"
                         f")), so they cannot be tagged")
    return BoundaryInfo(ids[near], np.full(len(points), -1, dtype=np.int16),
                        np.asarray(sample.normals, dtype=float)[near])


def tag_arrays(domain, points: np.ndarray, boundary: np.ndarray,
                spacing: float | None = None):
    """Per-particle tags, corner tags and normals (−1 / −1 / 0 at interior particles) and
    the tag names, from the domain's :func:`~sphpetsc.geometry.protocol.boundary_info` (or, for a
    domain that only has ``boundary_sample``, from that sample at ``spacing``)."""
    n, d = points.shape
    tags = np.full(n, -1, dtype=np.int16)
    corner = np.full(n, -1, dtype=np.int16)
    normals = np.zeros((n, d))
    if boundary.any():
        if (not callable(getattr(domain, "boundary_info", None))
                and callable(getattr(domain, "boundary_sample", None))
                and spacing is not None):
            info = _sample_info(domain, points[boundary], spacing)
        else:
            info = boundary_info(domain, points[boundary])
        tags[boundary] = info.tags
        corner[boundary] = info.corner_tags
        normals[boundary] = info.normals
    return tags, corner, normals, boundary_tags(domain)
