"""A PNG picture of a solution without ParaView: u (and the error) over the domain.

Called on one rank with gathered arrays. The particles are triangulated (Delaunay) and the
triangles whose centroid lies outside D (across a hole or a re-entrant corner) are masked,
so the colour never bleeds over a hole; the outline of every loop of ∂D is drawn on top.
"""

from __future__ import annotations

import numpy as np

from sphpetsc.geometry.protocol import Domain

__all__ = ["masked_triangulation", "plot_solution"]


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


def plot_solution(path, points: np.ndarray, u: np.ndarray, domain: Domain,
                  exact: np.ndarray | None = None, boundary: tuple | None = None,
                  title: str | None = None) -> str:
    """Draw u (and u − u_exact when ``exact`` is given) over ``domain`` into a PNG.

    Parameters
    ----------
    path : str or os.PathLike
        The PNG file; written atomically (:func:`sphpetsc.io.output.save_figure`).
    points : ndarray (n, 2)
        Interior particles (gathered from all ranks).
    u : ndarray (n,)
        Computed values at ``points``.
    domain : Domain
        For the outline and to mask triangles outside D.
    exact : ndarray (n,), optional
        Exact values at ``points``; adds a second panel with the error.
    boundary : (ndarray (m, 2), ndarray (m,)), optional
        Boundary particles and their values g, to close the picture up to ∂D.
    title : str, optional

    Returns
    -------
    str
        The path written.

    Raises
    ------
    ValueError
        If the arrays do not match or there are fewer than 3 points.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from sphpetsc.io.output import save_figure

    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    vals = np.asarray(u, dtype=float).ravel()
    if len(vals) != len(pts):
        raise ValueError(f"plot: {len(pts)} points but {len(vals)} values of u")
    ex = None if exact is None else np.asarray(exact, dtype=float).ravel()
    if ex is not None and len(ex) != len(pts):
        raise ValueError(f"plot: {len(pts)} points but {len(ex)} exact values")
    if boundary is not None:
        bp, bv = np.asarray(boundary[0], dtype=float).reshape(-1, 2), np.ravel(boundary[1])
        pts = np.vstack([pts, bp])
        vals = np.concatenate([vals, bv])
        if ex is not None:
            ex = np.concatenate([ex, bv])
    if len(pts) < 3:
        raise ValueError(f"plot: at least 3 points are needed, got {len(pts)}")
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
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    save_figure(fig, path, dpi=120)
    return str(path)
