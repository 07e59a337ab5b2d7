"""Where a plane x_a = c cuts the boundary of a 3D domain: the outline of a slice.

:func:`section` gives the curves of ∂D ∩ {x_a = c} as polylines in the plane's two other
coordinates (:func:`plane_axes`), for drawing the domain's section on a mid-plane slice
(:mod:`sphpetsc.io.plotting`). Two ways, by what the domain is:

- a closed triangulated surface (:class:`~sphpetsc.geometry.surface.SurfaceMesh`, anything
  with ``vertices`` and ``faces``): exact, one segment per triangle the plane crosses (a
  vertex exactly on the plane counts as above it, so each crossed triangle gives exactly
  one segment and no segment is doubled);
- any other domain (box, ball, shell, cylinder, their unions and differences): the zero
  contour (marching squares, :mod:`contourpy`) of the signed distance sampled on a
  ``resolution`` × ``resolution`` grid over the section of the bounding box. The curve is
  within a small fraction of a grid cell of ∂D where the distance is smooth (a sphere's
  circle to about (cell)²/r); a box corner is cut by less than one cell.
"""

from __future__ import annotations

import numpy as np

__all__ = ["mid_planes", "plane_axes", "section", "triangle_plane_segments"]

_AXES = {0: (1, 2), 1: (0, 2), 2: (0, 1)}


def plane_axes(axis: int) -> tuple[int, int]:
    """The two coordinates that span the plane normal to ``axis`` (0, 1, 2 = x, y, z), in
    the order a slice is drawn: x = const → (y, z), y = const → (x, z), z = const → (x, y)."""
    if axis not in _AXES:
        raise ValueError(f"axis must be 0, 1 or 2 (x, y, z), got {axis!r}")
    return _AXES[axis]


def mid_planes(domain) -> list[tuple[int, float]]:
    """The three planes through the centre of ``domain``'s bounding box: [(axis, c), …]
    for x, y and z."""
    b = np.asarray(domain.bounds, dtype=float)
    if len(b) != 6:
        raise ValueError(f"mid-planes need a 3D domain, got bounds {tuple(b)}")
    return [(a, float(0.5 * (b[a] + b[a + 3]))) for a in range(3)]


def triangle_plane_segments(triangles: np.ndarray, axis: int, value: float) -> np.ndarray:
    """The segments where the plane x_axis = value crosses the triangles (m, 3, 3).

    Returns
    -------
    ndarray (k, 2, 2)
        Segment k from ``[k, 0]`` to ``[k, 1]``, in the coordinates :func:`plane_axes`
        names. A vertex on the plane counts as above it (the tie rule).
    """
    tri = np.asarray(triangles, dtype=float).reshape(-1, 3, 3)
    a, b = plane_axes(axis)
    s = tri[:, :, axis] - value
    up = s >= 0.0
    cut = up.any(axis=1) & ~up.all(axis=1)
    tri, s, up = tri[cut], s[cut], up[cut]
    ends = []
    for i, j in ((0, 1), (1, 2), (2, 0)):
        cross = up[:, i] != up[:, j]
        t = np.where(cross, s[:, i] / np.where(cross, s[:, i] - s[:, j], 1.0), 0.0)
        p = tri[:, i] + t[:, None] * (tri[:, j] - tri[:, i])
        ends.append((cross, p[:, [a, b]]))
    # each crossed triangle has exactly two crossing edges: the first and the last of them
    mask = np.stack([c for c, _ in ends], axis=1)
    pts = np.stack([p for _, p in ends], axis=1)
    first = np.argmax(mask, axis=1)
    last = 2 - np.argmax(mask[:, ::-1], axis=1)
    rows = np.arange(len(tri))
    return np.stack([pts[rows, first], pts[rows, last]], axis=1)


def section(domain, axis: int, value: float, resolution: int = 400) -> list[np.ndarray]:
    """The curves of ∂D in the plane x_axis = value (module docstring).

    Parameters
    ----------
    domain
        A 3D domain (``bounds`` of six numbers and ``distance``; a surface mesh's
        ``vertices`` and ``faces`` are cut exactly).
    axis : int
        0, 1 or 2: the plane is x = value, y = value or z = value.
    value : float
    resolution : int
        Grid points per side for the distance contour (not used for surface meshes).

    Returns
    -------
    list of ndarray (k, 2)
        Polylines in the coordinates :func:`plane_axes` names (a mesh's are its segments,
        k = 2); empty when the plane misses D.
    """
    a, b = plane_axes(axis)
    faces = getattr(domain, "faces", None)
    vertices = getattr(domain, "vertices", None)
    if faces is not None and vertices is not None:
        return list(triangle_plane_segments(np.asarray(vertices)[np.asarray(faces)], axis,
                                            value))
    import contourpy

    lo, hi = np.asarray(domain.bounds[:3], dtype=float), np.asarray(domain.bounds[3:],
                                                                     dtype=float)
    pad = 0.02 * (hi - lo)  # so that the outline closes on the bounding box itself
    u = np.linspace(lo[a] - pad[a], hi[a] + pad[a], resolution)
    v = np.linspace(lo[b] - pad[b], hi[b] + pad[b], resolution)
    uu, vv = np.meshgrid(u, v)
    q = np.empty((uu.size, 3))
    q[:, axis], q[:, a], q[:, b] = value, uu.ravel(), vv.ravel()
    dist = np.asarray(domain.distance(q), dtype=float).reshape(uu.shape)
    lines = contourpy.contour_generator(u, v, dist).lines(0.0)
    return [np.asarray(c, dtype=float) for c in lines if len(c) > 1]
