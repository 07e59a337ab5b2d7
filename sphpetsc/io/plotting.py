"""A PNG picture of a solution without ParaView: u (and the error) over the domain.

Called on one rank with gathered arrays. In 2D the particles are triangulated (Delaunay)
and the triangles whose centroid lies outside D (across a hole or a re-entrant corner) are
masked, so the colour never bleeds over a hole; the outline of every loop of ∂D is drawn
on top.

In 3D (a domain with ``dim == 3``) the picture is three mid-plane slices, x, y and z
through the centre of the bounding box (:func:`mid_plane_slices`): the particles (interior
and boundary) within a slab of half-width :data:`SLAB` mean spacings of the plane,
projected onto it and triangulated as in 2D (the triangles whose centroid, on the plane,
lies outside D masked), coloured by their own values of u and of |u − u_exact|: the
particles' values, no interpolation. The domain's section is drawn on each slice
(:func:`sphpetsc.geometry.sections.section`: a surface mesh's triangles cut by the plane,
the zero contour of the signed distance for the other solids). The colour scale of each
quantity is shared by its three slices.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sphpetsc.geometry.protocol import Domain

__all__ = ["SLAB", "Slice", "masked_triangulation", "mid_plane_slices", "plot_solution"]

#: Half-width of a 3D slice's slab, in mean spacings (|D|/n)^(1/3) of the plotted points:
#: a slab one spacing thick holds about n^(2/3) of them, a layer.
SLAB = 0.5


def masked_triangulation(points: np.ndarray, domain: Domain):
    """A Delaunay triangulation of ``points`` with the triangles outside D masked (a
    triangle is outside when its centroid is: across a hole or a re-entrant corner)."""
    from matplotlib.tri import Triangulation

    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    tri = Triangulation(pts[:, 0], pts[:, 1])
    cen = pts[tri.triangles].mean(axis=1)
    spacing = float(np.sqrt(domain.area / len(pts)))
    tri.set_mask(domain.distance(cen) < -1e-9 * spacing)
    return tri


def _outlines(domain: Domain, spacing: float) -> list[np.ndarray]:
    """Closed curves of ∂D (one per loop) for drawing."""
    loops = getattr(domain, "loops", None)
    if loops is not None:  # Polygon
        return [np.vstack([v, v[:1]]) for v in loops]
    pts = domain.boundary_points(spacing)
    # curved or rectangular domains: split boundary_points into loops where they jump
    step = np.hypot(*np.diff(pts, axis=0).T)
    cut = np.flatnonzero(step > 4.0 * np.median(step)) + 1
    return [np.vstack([c, c[:1]]) for c in np.split(pts, cut)]


@dataclass(frozen=True)
class Slice:
    """One mid-plane slice of a 3D picture.

    Attributes
    ----------
    axis : int
        The plane is x_axis = value (0, 1, 2 = x, y, z).
    value : float
    coords : tuple of int
        The two coordinates drawn (:func:`sphpetsc.geometry.sections.plane_axes`).
    index : ndarray of int
        The points within the slab, into the arrays given.
    outline : list of ndarray (k, 2)
        The domain's section in the plane.
    """

    axis: int
    value: float
    coords: tuple[int, int]
    index: np.ndarray
    outline: list

    @property
    def label(self) -> str:
        return f"{'xyz'[self.axis]} = {self.value:.4g}"


def mid_plane_slices(points: np.ndarray, domain, slab: float = SLAB) -> list[Slice]:
    """The three mid-plane slices of ``points`` (n, 3) in a 3D ``domain``: the points
    within ``slab`` mean spacings (|D|/n)^(1/3) of each plane and the domain's section
    there (module docstring)."""
    from sphpetsc.geometry.sections import mid_planes, plane_axes, section

    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    half = slab * float((domain.area / max(len(pts), 1)) ** (1.0 / 3.0))
    return [Slice(axis, value, plane_axes(axis),
                  np.flatnonzero(np.abs(pts[:, axis] - value) <= half),
                  section(domain, axis, value))
            for axis, value in mid_planes(domain)]


def _slice_triangulation(points: np.ndarray, sl: Slice, domain):
    """The Delaunay triangulation of a slice's points projected onto its plane, the
    triangles whose centroid (on the plane) lies outside D masked."""
    from matplotlib.tri import Triangulation

    a, b = sl.coords
    p = points[sl.index]
    tri = Triangulation(p[:, a], p[:, b])
    cen2 = p[tri.triangles][:, :, [a, b]].mean(axis=1)
    cen = np.empty((len(cen2), 3))
    cen[:, sl.axis], cen[:, a], cen[:, b] = sl.value, cen2[:, 0], cen2[:, 1]
    spacing = float((domain.area / len(points)) ** (1.0 / 3.0))
    tri.set_mask(domain.distance(cen) < -1e-9 * spacing)
    return tri


def _plot_slices(plt, pts, vals, ex, domain):
    """The figure of the three mid-plane slices (rows u and |u − u_exact|)."""
    from matplotlib.collections import LineCollection

    slices = mid_plane_slices(pts, domain)
    thin = [s.label for s in slices if len(s.index) < 3]
    if thin:
        raise ValueError(f"plot: fewer than 3 particles near the mid-plane(s) "
                         f"{', '.join(thin)}; plot more particles")
    panels = [("u", vals, "viridis")]
    if ex is not None:
        panels.append(("|u − u_exact|", np.abs(vals - ex), "magma"))
    b = np.asarray(domain.bounds, dtype=float)
    fig, axes = plt.subplots(len(panels), 3, figsize=(15.0, 4.4 * len(panels) + 0.6),
                             squeeze=False, layout="constrained")
    tris = [_slice_triangulation(pts, s, domain) for s in slices]
    for row, (name, v, cmap) in zip(axes, panels):
        shown = np.concatenate([v[s.index] for s in slices])
        lo, hi = float(shown.min()), float(shown.max())
        levels = np.linspace(lo, hi if hi > lo else lo + 1e-300, 25)
        for ax, s, tri in zip(row, slices, tris):
            cs = ax.tricontourf(tri, v[s.index], levels=levels, cmap=cmap, extend="both")
            ax.add_collection(LineCollection(s.outline, colors="black", linewidths=0.9))
            ca, cb = s.coords
            ax.set_xlim(b[ca], b[ca + 3])
            ax.set_ylim(b[cb], b[cb + 3])
            ax.set_aspect("equal")
            ax.set_title(f"{name}, {s.label} ({len(s.index):,} particles)", fontsize=10)
            ax.set_xlabel("xyz"[ca])
            ax.set_ylabel("xyz"[cb])
        fig.colorbar(cs, ax=list(row), shrink=0.85)
    return fig


def plot_solution(path, points: np.ndarray, u: np.ndarray, domain: Domain,
                  exact: np.ndarray | None = None, boundary: tuple | None = None,
                  title: str | None = None) -> str:
    """Draw u (and the error when ``exact`` is given) over ``domain`` into a PNG.

    In 2D: u and u − u_exact over D. In 3D: u and |u − u_exact| on the three mid-plane
    slices (module docstring, :func:`mid_plane_slices`).

    Parameters
    ----------
    path : str or os.PathLike
        The PNG file; written atomically (:func:`sphpetsc.io.output.save_figure`).
    points : ndarray (n, d)
        Interior particles (gathered from all ranks), d the domain's dimension.
    u : ndarray (n,)
        Computed values at ``points``.
    domain : Domain
        For the outline (the section, in 3D) and to mask triangles outside D.
    exact : ndarray (n,), optional
        Exact values at ``points``; adds the error panel(s).
    boundary : (ndarray (m, d), ndarray (m,)), optional
        Boundary particles and their values g, to close the picture up to ∂D.
    title : str, optional

    Returns
    -------
    str
        The path written.

    Raises
    ------
    ValueError
        If the arrays do not match, there are fewer than 3 points, or (3D) fewer than 3
        near a mid-plane.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from sphpetsc.io.output import save_figure

    dim = int(getattr(domain, "dim", 2))
    pts = np.asarray(points, dtype=float).reshape(-1, dim)
    vals = np.asarray(u, dtype=float).ravel()
    if len(vals) != len(pts):
        raise ValueError(f"plot: {len(pts)} points but {len(vals)} values of u")
    ex = None if exact is None else np.asarray(exact, dtype=float).ravel()
    if ex is not None and len(ex) != len(pts):
        raise ValueError(f"plot: {len(pts)} points but {len(ex)} exact values")
    if boundary is not None:
        bp, bv = np.asarray(boundary[0], dtype=float).reshape(-1, dim), np.ravel(boundary[1])
        pts = np.vstack([pts, bp])
        vals = np.concatenate([vals, bv])
        if ex is not None:
            ex = np.concatenate([ex, bv])
    if len(pts) < 3:
        raise ValueError(f"plot: at least 3 points are needed, got {len(pts)}")
    if dim == 3:
        fig = _plot_slices(plt, pts, vals, ex, domain)
    else:
        fig = _plot_plane(plt, pts, vals, ex, domain)
    if title:
        fig.suptitle(title)
    if dim == 2:
        fig.tight_layout()
    save_figure(fig, path, dpi=120)
    return str(path)


def _plot_plane(plt, pts, vals, ex, domain):
    """The 2D figure: u and u − u_exact over D."""
    tri = masked_triangulation(pts, domain)
    spacing = float(np.sqrt(domain.area / len(pts)))
    panels = [("u", vals)] + ([("error u − u_exact", vals - ex)] if ex is not None else [])
    x0, y0, x1, y1 = domain.bounds
    aspect = (y1 - y0) / max(x1 - x0, 1e-300)
    fig, axes = plt.subplots(1, len(panels), figsize=(5.2 * len(panels), 4.6 * min(max(
        aspect, 0.4), 2.0) + 0.6), squeeze=False)
    outlines = _outlines(domain, spacing)
    for ax, (name, v) in zip(axes[0], panels):
        cs = ax.tricontourf(tri, v, levels=24, cmap="viridis" if name == "u" else "RdBu_r")
        fig.colorbar(cs, ax=ax, shrink=0.85)
        for c in outlines:
            ax.plot(c[:, 0], c[:, 1], color="black", linewidth=0.9)
        ax.set_aspect("equal")
        ax.set_title(name)
        ax.set_xlabel("x")
        ax.set_ylabel("y")
    return fig
