"""Domains D ⊂ R²: what the method needs to know about the region.

The assembly uses only the :class:`Domain` protocol (inside test, distance to ∂D,
projection onto ∂D, boundary sampling), so a new shape (polygons, later) is a new class,
not a change to the stencil code.

Boundary tags name the parts of ∂D that carry a condition (:func:`boundary_tags`):
rectangle ``left right bottom top``, disk ``boundary``, annulus ``inner outer``, the L
shape's six edges (:data:`LSHAPE_TAGS`), a polygon's loops (``outer``, ``hole1``, …) or
the names it was given per loop or per edge; ``all`` selects every tag on every domain.
:func:`boundary_info` gives the tag and the outward unit normal of points on ∂D, with the
corner rule: a point at a vertex takes the tag of the side leaving it (walking with D on
the left), the arriving side's tag as its corner tag when the two differ, and the
bisector of the two normals. Set operations on polygons (``-``, ``|``) give the result
the default loop names.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple, Protocol, runtime_checkable

import numpy as np

__all__ = ["ALL", "Annulus", "BoundaryInfo", "Disk", "Domain", "LShape", "Polygon",
           "Rectangle", "UnitSquare", "boundary_info", "boundary_tags", "domain_from_spec"]


@runtime_checkable
class Domain(Protocol):
    """What the method asks of a domain. All methods take points of shape (n, 2)."""

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) of a box that contains D."""

    @property
    def area(self) -> float:
        """|D|."""

    @property
    def perimeter(self) -> float:
        """Length of ∂D."""

    def distance(self, points: np.ndarray) -> np.ndarray:
        """Signed distance to ∂D: positive inside, zero on ∂D, negative outside."""

    def project(self, points: np.ndarray) -> np.ndarray:
        """The nearest point of ∂D to each point."""

    def boundary_points(self, spacing: float) -> np.ndarray:
        """Points along ∂D about ``spacing`` apart (corners included), in a fixed order."""

    # Optional, and every built-in domain has them: ``boundary_tags()`` (the names of the
    # parts of ∂D) and ``boundary_info(points)`` (their tags and outward normals, see
    # :func:`boundary_info`); ``boundary_count(spacing)`` (how many
    # points boundary_points makes) and ``boundary_block(spacing, start, stop)`` (just the
    # points [start, stop) of that order), so that each rank builds only its own share
    # (particles.boundary_share). A domain without them is sliced from the whole set.


#: The tag that selects every part of ∂D, on every domain (no edge carries it itself).
ALL = "all"


class BoundaryInfo(NamedTuple):
    """What a domain says about points on its boundary (see :func:`boundary_info`).

    Attributes
    ----------
    tags : ndarray of int16, shape (m,)
        Index of each point's tag in the domain's :func:`boundary_tags`.
    corner_tags : ndarray of int16, shape (m,)
        At a corner between two differently tagged sides: the tag of the other side (the
        side that arrives at the vertex); −1 everywhere else.
    normals : ndarray, shape (m, d)
        Outward unit normals; at a vertex the normalised sum of its two sides' normals.
    """

    tags: np.ndarray
    corner_tags: np.ndarray
    normals: np.ndarray


def _unit(v: np.ndarray) -> np.ndarray:
    """Rows of ``v`` scaled to unit length (a zero row stays zero)."""
    n = np.linalg.norm(v, axis=1, keepdims=True)
    return v / np.where(n > 0, n, 1.0)


def _tolerance(domain) -> float:
    """Points closer than this to a vertex are at the vertex (a relative 1e-9)."""
    x0, y0, x1, y1 = domain.bounds
    return 1e-9 * max(x1 - x0, y1 - y0)


def boundary_tags(domain) -> tuple[str, ...]:
    """The names of the parts of ∂D, in tag-id order (``all`` is implicit, not listed).

    Built-in domains: rectangle ``left right bottom top``; disk ``boundary``; annulus
    ``inner outer``; polygon ``outer hole1 hole2 …`` by loop, or the names it was given
    (the L shape's six edges, a polygon file's ``# name`` lines, a mesh's physical groups).
    Another :class:`Domain` has the single tag ``boundary``.
    """
    fun = getattr(domain, "boundary_tags", None)
    if callable(fun):
        return tuple(fun())
    fun = getattr(domain, "tags", None)  # the solids' name (geometry.solids), with "all"
    if callable(fun):
        return tuple(t for t in fun() if t != ALL)
    return ("boundary",)


def boundary_info(domain, points: np.ndarray) -> BoundaryInfo:
    """Tags and outward unit normals of points on ∂D.

    Parameters
    ----------
    domain : Domain
    points : array_like, shape (m, d)
        Points on ∂D (as :meth:`Domain.boundary_points` makes them, or a user's boundary
        particles, within a relative 1e-9 of ∂D).

    Returns
    -------
    BoundaryInfo

    Notes
    -----
    The corner rule, on every domain with corners: a point at a vertex (within a relative
    1e-9 of the domain's size) takes the tag of the side that *leaves* the vertex, walking
    ∂D with the domain on the left (outer loop counter-clockwise, holes clockwise); so the
    unit square's (0, 0) is ``bottom``, (1, 0) ``right``, (1, 1) ``top``, (0, 1) ``left``.
    If the arriving side has another tag, that tag is its ``corner_tags`` entry, so that a
    later rule (Dirichlet wins where a Dirichlet and a Neumann side meet) can see both.
    The normal at a vertex is the bisector: the normalised sum of the two sides' outward
    normals (it points out of D at convex and at re-entrant corners alike). Normals are
    analytic on rectangles, disks, annuli and polygon edges. A domain without its own
    ``boundary_info`` and with one tag gets tag 0 and the normal −∇(distance) by central
    differences; with several tags it raises ``ValueError``.
    """
    fun = getattr(domain, "boundary_info", None)
    if callable(fun):
        return fun(points)
    if len(boundary_tags(domain)) > 1:
        raise ValueError(f"{type(domain).__name__} has the boundary tags "
                         f"{', '.join(boundary_tags(domain))} but cannot tell them at given "
                         "points (it has no boundary_info); tag its own boundary sample "
                         "instead")
    p = np.asarray(points, dtype=float)
    d = p.shape[1] if p.ndim == 2 else 2
    p = p.reshape(-1, d)
    m = len(p)
    lo, hi = np.asarray(domain.bounds[:d]), np.asarray(domain.bounds[d:])
    eps = 1e-6 * float(np.max(hi - lo))
    grad = np.empty((m, d))
    for j in range(d):
        e = np.zeros(d)
        e[j] = eps
        grad[:, j] = (domain.distance(p + e) - domain.distance(p - e)) / (2 * eps)
    return BoundaryInfo(np.zeros(m, dtype=np.int16), np.full(m, -1, dtype=np.int16),
                        _unit(-grad))


def _block(total: int, start: int, stop: int | None) -> np.ndarray:
    """The point indices [start, stop) of a boundary of ``total`` points."""
    stop = total if stop is None else stop
    if not 0 <= start <= stop <= total:
        raise ValueError(f"boundary block [{start}, {stop}) is not within [0, {total})")
    return np.arange(start, stop)


@dataclass(frozen=True)
class Rectangle:
    """The axis-aligned rectangle [x0, x1] × [y0, y1]."""

    x0: float = 0.0
    y0: float = 0.0
    x1: float = 1.0
    y1: float = 1.0

    def __post_init__(self):
        vals = (self.x0, self.y0, self.x1, self.y1)
        if not all(np.isfinite(v) for v in vals) or not (self.x1 > self.x0 and self.y1 > self.y0):
            raise ValueError(
                f"rectangle needs finite x0 < x1 and y0 < y1, got x0={self.x0}, x1={self.x1}, "
                f"y0={self.y0}, y1={self.y1}"
            )

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        return (self.x0, self.y0, self.x1, self.y1)

    @property
    def width(self) -> float:
        return self.x1 - self.x0

    @property
    def height(self) -> float:
        return self.y1 - self.y0

    @property
    def area(self) -> float:
        return self.width * self.height

    @property
    def perimeter(self) -> float:
        return 2.0 * (self.width + self.height)

    def distance(self, points: np.ndarray) -> np.ndarray:
        p = np.asarray(points, dtype=float)
        x, y = p[:, 0], p[:, 1]
        inside = np.minimum.reduce([x - self.x0, self.x1 - x, y - self.y0, self.y1 - y])
        # outside: Euclidean distance to the box, negated
        dx = np.maximum.reduce([self.x0 - x, np.zeros_like(x), x - self.x1])
        dy = np.maximum.reduce([self.y0 - y, np.zeros_like(y), y - self.y1])
        return np.where(inside >= 0.0, inside, -np.hypot(dx, dy))

    def project(self, points: np.ndarray) -> np.ndarray:
        p = np.array(points, dtype=float)
        x = np.clip(p[:, 0], self.x0, self.x1)
        y = np.clip(p[:, 1], self.y0, self.y1)
        d = np.column_stack([x - self.x0, self.x1 - x, y - self.y0, self.y1 - y])
        side = np.argmin(d, axis=1)
        x = np.select([side == 0, side == 1], [self.x0, self.x1], x)
        y = np.select([side == 2, side == 3], [self.y0, self.y1], y)
        return np.column_stack([x, y])

    #: Tag names; the sides in boundary order (bottom, right, top, left) have ids 2, 1, 3, 0.
    TAGS = ("left", "right", "bottom", "top")
    _NORMALS = np.array([[-1.0, 0.0], [1.0, 0.0], [0.0, -1.0], [0.0, 1.0]])

    def boundary_tags(self) -> tuple[str, ...]:
        return self.TAGS

    def boundary_info(self, points: np.ndarray) -> BoundaryInfo:
        """Tags and normals of points on the sides (corner rule: :func:`boundary_info`)."""
        p = _points(points)
        x, y = p[:, 0], p[:, 1]
        tol = _tolerance(self)
        sx = np.where(np.abs(x - self.x0) <= np.abs(self.x1 - x), 0, 1)  # left / right
        dx = np.minimum(np.abs(x - self.x0), np.abs(self.x1 - x))
        sy = np.where(np.abs(y - self.y0) <= np.abs(self.y1 - y), 2, 3)  # bottom / top
        dy = np.minimum(np.abs(y - self.y0), np.abs(self.y1 - y))
        side = np.where(dx <= dy, sx, sy)
        normals = self._NORMALS[side]
        corner = np.full(len(p), -1, dtype=np.int16)
        at = (dx <= tol) & (dy <= tol)
        if at.any():
            # counter-clockwise, the side leaving each corner: (x0, y0) bottom, (x1, y0)
            # right, (x1, y1) top, (x0, y1) left; the arriving one is the corner tag
            leave = np.where(sx == 0, np.where(sy == 2, 2, 0), np.where(sy == 2, 1, 3))
            arrive = np.where(sx == 0, np.where(sy == 2, 0, 3), np.where(sy == 2, 2, 1))
            side = np.where(at, leave, side)
            corner[at] = arrive[at]
            normals = np.where(at[:, None], _unit(self._NORMALS[sx] + self._NORMALS[sy]),
                               normals)
        return BoundaryInfo(side.astype(np.int16), corner, normals)

    def side_counts(self, spacing: float) -> tuple[int, int]:
        """Segments along x and along y for boundary particles about ``spacing`` apart."""
        return max(1, round(self.width / spacing)), max(1, round(self.height / spacing))

    def boundary_points(self, spacing: float) -> np.ndarray:
        return self.boundary_block(spacing)

    def boundary_count(self, spacing: float) -> int:
        nx, ny = self.side_counts(_spacing(spacing))
        return 2 * (nx + ny)

    def boundary_block(self, spacing: float, start: int = 0, stop: int | None = None
                       ) -> np.ndarray:
        nx, ny = self.side_counts(_spacing(spacing))
        return self.boundary_points_counts(nx, ny, start, stop)

    def boundary_points_counts(self, nx: int, ny: int, start: int = 0,
                               stop: int | None = None) -> np.ndarray:
        """Boundary particles with ``nx`` segments along x and ``ny`` along y, counter-clockwise
        from (x0, y0); 2 (nx + ny) points, or just the points [start, stop) of them."""
        k = _block(2 * (nx + ny), start, stop)
        ends = np.cumsum([nx, ny, nx, ny])
        side = np.searchsorted(ends, k, side="right")
        t = (k - (ends - [nx, ny, nx, ny])[side]) / np.array([nx, ny, nx, ny])[side]
        w, hgt = self.width, self.height
        x = np.select([side == 0, side == 1, side == 2],
                      [self.x0 + w * t, self.x1, self.x1 - w * t], self.x0)
        y = np.select([side == 0, side == 1, side == 2],
                      [self.y0, self.y0 + hgt * t, self.y1], self.y1 - hgt * t)
        return np.column_stack([x, y])


def UnitSquare() -> Rectangle:
    """The unit square [0, 1]², the paper's domain."""
    return Rectangle(0.0, 0.0, 1.0, 1.0)


# ---------------------------------------------------------------------------- curved domains


def _points(points: np.ndarray) -> np.ndarray:
    p = np.asarray(points, dtype=float)
    return p.reshape(-1, 2)


def _spacing(spacing: float) -> float:
    if not (spacing > 0 and np.isfinite(spacing)):
        raise ValueError(f"boundary spacing must be positive, got {spacing!r}")
    return spacing


def _circle_count(r: float, spacing: float) -> int:
    return max(8, round(2.0 * np.pi * r / _spacing(spacing)))


def _circle_points(cx: float, cy: float, r: float, spacing: float, clockwise: bool = False,
                   start: int = 0, stop: int | None = None) -> np.ndarray:
    """Points on a circle at equal arc length about ``spacing`` apart (at least 8), or the
    points [start, stop) of them."""
    n = _circle_count(r, spacing)
    t = 2.0 * np.pi * _block(n, start, stop) / n
    if clockwise:
        t = -t
    return np.column_stack([cx + r * np.cos(t), cy + r * np.sin(t)])


def _onto_circle(p: np.ndarray, cx: float, cy: float, r: float) -> np.ndarray:
    v = p - (cx, cy)
    rr = np.hypot(v[:, 0], v[:, 1])
    safe = np.where(rr > 0.0, rr, 1.0)
    u = np.where((rr > 0.0)[:, None], v / safe[:, None], np.array([1.0, 0.0]))
    return np.array([cx, cy]) + r * u


def _check_finite(name: str, **vals: float) -> None:
    bad = {k: v for k, v in vals.items() if not (isinstance(v, (int, float, np.floating,
                                                                 np.integer))
                                                 and np.isfinite(v))}
    if bad:
        raise ValueError(f"{name} needs finite numbers, got {bad}")


@dataclass(frozen=True)
class Disk:
    """The disk |x − c| < r, with its exact circular boundary."""

    cx: float = 0.0
    cy: float = 0.0
    r: float = 1.0

    def __post_init__(self):
        _check_finite("disk", cx=self.cx, cy=self.cy, r=self.r)
        if not self.r > 0:
            raise ValueError(f"disk needs a radius r > 0, got r={self.r}")

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        return (self.cx - self.r, self.cy - self.r, self.cx + self.r, self.cy + self.r)

    @property
    def area(self) -> float:
        return float(np.pi * self.r**2)

    @property
    def perimeter(self) -> float:
        return float(2.0 * np.pi * self.r)

    def distance(self, points: np.ndarray) -> np.ndarray:
        p = _points(points)
        return self.r - np.hypot(p[:, 0] - self.cx, p[:, 1] - self.cy)

    def project(self, points: np.ndarray) -> np.ndarray:
        return _onto_circle(_points(points), self.cx, self.cy, self.r)

    def boundary_points(self, spacing: float) -> np.ndarray:
        return _circle_points(self.cx, self.cy, self.r, spacing)

    def boundary_tags(self) -> tuple[str, ...]:
        return ("boundary",)

    def boundary_info(self, points: np.ndarray) -> BoundaryInfo:
        """Tag 0 (``boundary``) and the radial normal (x − c)/|x − c|."""
        p = _points(points)
        return BoundaryInfo(np.zeros(len(p), dtype=np.int16),
                            np.full(len(p), -1, dtype=np.int16),
                            _unit(p - (self.cx, self.cy)))

    def boundary_count(self, spacing: float) -> int:
        return _circle_count(self.r, spacing)

    def boundary_block(self, spacing: float, start: int = 0, stop: int | None = None
                       ) -> np.ndarray:
        return _circle_points(self.cx, self.cy, self.r, spacing, start=start, stop=stop)


@dataclass(frozen=True)
class Annulus:
    """The ring r0 < |x − c| < r1, with its two exact circles (outer first)."""

    cx: float = 0.0
    cy: float = 0.0
    r0: float = 0.5
    r1: float = 1.0

    def __post_init__(self):
        _check_finite("annulus", cx=self.cx, cy=self.cy, r0=self.r0, r1=self.r1)
        if not 0 < self.r0 < self.r1:
            raise ValueError(f"annulus needs radii 0 < r0 < r1, got r0={self.r0}, r1={self.r1}")

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        return (self.cx - self.r1, self.cy - self.r1, self.cx + self.r1, self.cy + self.r1)

    @property
    def area(self) -> float:
        return float(np.pi * (self.r1**2 - self.r0**2))

    @property
    def perimeter(self) -> float:
        return float(2.0 * np.pi * (self.r0 + self.r1))

    def distance(self, points: np.ndarray) -> np.ndarray:
        p = _points(points)
        rr = np.hypot(p[:, 0] - self.cx, p[:, 1] - self.cy)
        return np.minimum(rr - self.r0, self.r1 - rr)

    def project(self, points: np.ndarray) -> np.ndarray:
        p = _points(points)
        rr = np.hypot(p[:, 0] - self.cx, p[:, 1] - self.cy)
        inner = np.abs(rr - self.r0) < np.abs(self.r1 - rr)
        out = _onto_circle(p, self.cx, self.cy, self.r1)
        out[inner] = _onto_circle(p[inner], self.cx, self.cy, self.r0)
        return out

    def boundary_points(self, spacing: float) -> np.ndarray:
        return self.boundary_block(spacing)

    def boundary_tags(self) -> tuple[str, ...]:
        return ("inner", "outer")

    def boundary_info(self, points: np.ndarray) -> BoundaryInfo:
        """``inner`` (0) or ``outer`` (1) by the nearer circle (as :meth:`project`); the
        normal is radial, pointing towards the centre on the inner circle."""
        p = _points(points)
        rr = np.hypot(p[:, 0] - self.cx, p[:, 1] - self.cy)
        inner = np.abs(rr - self.r0) < np.abs(self.r1 - rr)
        radial = _unit(p - (self.cx, self.cy))
        return BoundaryInfo(np.where(inner, 0, 1).astype(np.int16),
                            np.full(len(p), -1, dtype=np.int16),
                            np.where(inner[:, None], -radial, radial))

    def boundary_count(self, spacing: float) -> int:
        return _circle_count(self.r1, spacing) + _circle_count(self.r0, spacing)

    def boundary_block(self, spacing: float, start: int = 0, stop: int | None = None
                       ) -> np.ndarray:
        """The outer circle's points, then the inner one's (clockwise)."""
        n1 = _circle_count(self.r1, spacing)
        lo = start
        hi = start + len(_block(self.boundary_count(spacing), start, stop))
        return np.vstack([
            _circle_points(self.cx, self.cy, self.r1, spacing, start=min(lo, n1),
                           stop=min(hi, n1)),
            _circle_points(self.cx, self.cy, self.r0, spacing, clockwise=True,
                           start=max(lo - n1, 0), stop=max(hi - n1, 0))])

    def to_polygon(self, n: int = 256) -> Polygon:
        """The annulus as a polygon of ``n`` vertices per circle (for composition)."""
        return Polygon(_circle_points(self.cx, self.cy, self.r1, 2 * np.pi * self.r1 / n),
                       [_circle_points(self.cx, self.cy, self.r0, 2 * np.pi * self.r0 / n)])


def _disk_to_polygon(self: Disk, n: int = 256) -> Polygon:
    """The disk as a polygon of ``n`` vertices (for composition with :class:`Polygon`)."""
    return Polygon(_circle_points(self.cx, self.cy, self.r, 2 * np.pi * self.r / n))


def _rectangle_to_polygon(self: Rectangle) -> Polygon:
    """The rectangle as a :class:`Polygon` (for composition)."""
    return Polygon([(self.x0, self.y0), (self.x1, self.y0), (self.x1, self.y1),
                    (self.x0, self.y1)])


Disk.to_polygon = _disk_to_polygon
Rectangle.to_polygon = _rectangle_to_polygon


# ---------------------------------------------------------------------------- polygons

_CORNER_ANGLE = np.deg2rad(10.0)  # a vertex turning more than this keeps a boundary particle
_LEAF = 4  # segments per leaf of the bounding-volume tree


def _loop_array(loop, name: str, kept: bool = False):
    """A loop as a (k, 2) float array without repeated (closing) vertices (and, with
    ``kept``, the indices of the vertices kept and the number given)."""
    try:
        v = np.asarray(loop, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"polygon {name} must be a sequence of (x, y) vertices") from None
    if v.ndim != 2 or v.shape[1] != 2:
        raise ValueError(f"polygon {name} must be an array of (x, y) vertices, got shape "
                         f"{v.shape}")
    if not np.all(np.isfinite(v)):
        raise ValueError(f"polygon {name} has NaN or infinite coordinates")
    given = len(v)
    idx = np.arange(given)
    if len(v):
        keep = np.any(v != np.roll(v, 1, axis=0), axis=1)  # drop repeats, incl. closing one
        if not keep.any():
            keep[0] = True
        v = v[keep]
        idx = idx[keep]
    if len(v) < 3:
        raise ValueError(f"polygon {name} has {len(v)} distinct vertices; a loop needs at "
                         "least 3")
    return (v, (idx, given)) if kept else v


def check_tag_name(name) -> str:
    """A boundary tag name: a non-empty string without ':' (the CLI's separator)."""
    if not isinstance(name, str) or not name.strip() or ":" in name:
        raise ValueError(f"a boundary tag name must be a non-empty string without ':', got "
                         f"{name!r}")
    name = name.strip()
    if name == ALL:
        raise ValueError(f"the boundary tag name {ALL!r} is reserved (it selects every tag)")
    return name


def _edge_names(names, kept, default: str, loop: int) -> list[str]:
    """One tag name per edge of a loop after its repeated vertices were dropped.

    ``names`` is None (``default`` for every edge), one name, or one name per given edge.
    A kept vertex's edge runs to the next kept vertex; of the given edges between them
    only the last has a length (the others join repeats), so it gives the name.
    """
    idx, given = kept
    if names is None or isinstance(names, str):
        return [check_tag_name(default if names is None else names)] * len(idx)
    names = list(names)
    if len(names) != given:
        raise ValueError(f"polygon names of loop {loop} give {len(names)} edge name(s) for "
                         f"{given} vertices; give one name per edge, or one for the loop")
    names = [check_tag_name(n) for n in names]
    nxt = np.append(idx[1:], idx[0] + given)
    return [names[(j - 1) % given] for j in nxt]


def _signed_area(v: np.ndarray) -> float:
    x, y = v[:, 0], v[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def _where(reason: str) -> str:
    """' near (x, y)' from a GEOS validity reason such as 'Self-intersection[0.5 0.5]'."""
    if "[" in reason and reason.endswith("]"):
        try:
            xy = [float(s) for s in reason[reason.index("[") + 1:-1].split()[:2]]
            return f" near ({xy[0]:.6g}, {xy[1]:.6g})"
        except ValueError:
            pass
    return ""


def _build_tree(a: np.ndarray, b: np.ndarray):
    """A bounding-volume tree over segments a→b: (perm, lo, hi, left, right, start, end)."""
    m = len(a)
    mid = 0.5 * (a + b)
    perm = np.arange(m)
    lo, hi, left, right, start, end = [], [], [], [], [], []
    segmin, segmax = np.minimum(a, b), np.maximum(a, b)

    def node(s: int, e: int) -> int:
        k = len(lo)
        idx = perm[s:e]
        lo.append(segmin[idx].min(axis=0))
        hi.append(segmax[idx].max(axis=0))
        left.append(-1)
        right.append(-1)
        start.append(s)
        end.append(e)
        return k

    root = node(0, m)
    stack = [root]
    while stack:
        k = stack.pop()
        s, e = start[k], end[k]
        if e - s <= _LEAF:
            continue
        idx = perm[s:e]
        ext = mid[idx].max(axis=0) - mid[idx].min(axis=0)
        axis = int(np.argmax(ext))
        half = (e - s) // 2
        order = np.argpartition(mid[idx, axis], half)
        perm[s:e] = idx[order]
        left[k] = node(s, s + half)
        right[k] = node(s + half, e)
        stack.extend([left[k], right[k]])
    return (perm, np.array(lo), np.array(hi), np.array(left, dtype=np.int64),
            np.array(right, dtype=np.int64), np.array(start, dtype=np.int64),
            np.array(end, dtype=np.int64))


_NEAREST = None


def _nearest_kernel():
    """The compiled nearest-segment query (numba, compiled once and cached on disk)."""
    global _NEAREST
    if _NEAREST is None:
        import numba

        @numba.njit(cache=True, nogil=True)
        def nearest(px, py, order, ax, ay, bx, by, prv, nxt, lo, hi, left, right, start, end,
                    dist, qx, qy, sign, seg):
            stack = np.empty(128, dtype=np.int64)
            prev = 0
            for ii in range(order.size):
                i = order[ii]
                x, y = px[i], py[i]
                # the previous point's nearest segment bounds this one's distance
                ex, ey = bx[prev] - ax[prev], by[prev] - ay[prev]
                ll = ex * ex + ey * ey
                t = ((x - ax[prev]) * ex + (y - ay[prev]) * ey) / ll if ll > 0 else 0.0
                t = min(1.0, max(0.0, t))
                bqx, bqy = ax[prev] + t * ex, ay[prev] + t * ey
                best = (x - bqx) ** 2 + (y - bqy) ** 2
                bseg, bt = prev, t
                stack[0] = 0
                top = 1
                while top > 0:
                    top -= 1
                    k = stack[top]
                    ddx = max(lo[k, 0] - x, 0.0, x - hi[k, 0])
                    ddy = max(lo[k, 1] - y, 0.0, y - hi[k, 1])
                    if ddx * ddx + ddy * ddy >= best:
                        continue
                    if left[k] < 0:
                        for s in range(start[k], end[k]):
                            ex, ey = bx[s] - ax[s], by[s] - ay[s]
                            ll = ex * ex + ey * ey
                            t = ((x - ax[s]) * ex + (y - ay[s]) * ey) / ll if ll > 0 else 0.0
                            t = min(1.0, max(0.0, t))
                            cx, cy = ax[s] + t * ex, ay[s] + t * ey
                            d2 = (x - cx) ** 2 + (y - cy) ** 2
                            if d2 < best:
                                best, bqx, bqy, bseg, bt = d2, cx, cy, s, t
                        continue
                    lch, rch = left[k], right[k]
                    dlx = max(lo[lch, 0] - x, 0.0, x - hi[lch, 0])
                    dly = max(lo[lch, 1] - y, 0.0, y - hi[lch, 1])
                    drx = max(lo[rch, 0] - x, 0.0, x - hi[rch, 0])
                    dry = max(lo[rch, 1] - y, 0.0, y - hi[rch, 1])
                    dl, dr = dlx * dlx + dly * dly, drx * drx + dry * dry
                    # the nearer child is searched first (pushed last); far ones are skipped
                    if dl <= dr:
                        if dr < best:
                            stack[top] = rch
                            top += 1
                        if dl < best:
                            stack[top] = lch
                            top += 1
                    else:
                        if dl < best:
                            stack[top] = lch
                            top += 1
                        if dr < best:
                            stack[top] = rch
                            top += 1
                prev = bseg
                dist[i] = np.sqrt(best)
                qx[i] = bqx
                qy[i] = bqy
                # inside/outside from the nearest feature (the domain is left of every
                # edge): an edge's side, or at a vertex the sum of its two edges' outward
                # normals (the pseudo-normal)
                s = bseg
                ex, ey = bx[s] - ax[s], by[s] - ay[s]
                if 0.0 < bt < 1.0:
                    side = ex * (y - ay[s]) - ey * (x - ax[s])
                else:
                    o = prv[s] if bt <= 0.0 else nxt[s]
                    fx, fy = bx[o] - ax[o], by[o] - ay[o]
                    l1 = np.sqrt(ex * ex + ey * ey)
                    l2 = np.sqrt(fx * fx + fy * fy)
                    nx = ey / l1 + fy / l2
                    ny = -ex / l1 - fx / l2
                    side = -((x - bqx) * nx + (y - bqy) * ny)
                sign[i] = 1.0 if side > 0.0 else -1.0
                seg[i] = bseg

        _NEAREST = nearest
    return _NEAREST


def _spatial_order(p: np.ndarray, bounds) -> np.ndarray:
    """An order of the points along the rows of a grid of about one point per cell,
    snaking, so that consecutive points are near each other (the previous nearest
    segment is then a tight first bound)."""
    n = len(p)
    if n < 64:
        return np.arange(n)
    x0, y0, x1, y1 = bounds
    w = max(x1 - x0, y1 - y0, 1e-300)
    cells = max(1, int(np.sqrt(n)))
    ix = np.clip(((p[:, 0] - x0) / w * cells).astype(np.int64), -1, cells)
    iy = np.clip(((p[:, 1] - y0) / w * cells).astype(np.int64), -1, cells)
    ix = np.where(iy % 2 == 0, ix, cells - ix)  # snake: neighbours across row ends too
    return np.argsort((iy + 1) * (cells + 3) + ix + 1, kind="stable")


class Polygon:
    """A polygon with straight edges: an outer loop and any number of holes.

    Parameters
    ----------
    outer : array_like, shape (k, 2)
        Vertices of the outer loop, in either orientation (a repeated closing vertex is
        dropped). Non-convex loops are fine.
    holes : sequence of array_like, optional
        Vertex loops of the holes, each strictly inside the outer loop (touching at a point
        is allowed) and not overlapping another hole.
    names : sequence, optional
        Boundary tags, one entry per loop (outer first): ``None`` (the default name,
        ``outer``, ``hole1``, ``hole2``, … by loop), a name for the whole loop, or a
        sequence of names, one per edge (edge i runs from vertex i to vertex i + 1 of the
        loop as given). A name is a non-empty string without ``:``; ``all`` is reserved
        (it selects every tag).

    Notes
    -----
    Loops are stored with the domain on their left: the outer loop counter-clockwise, holes
    clockwise. Queries are vectorised: ``distance`` and ``project`` search a bounding-volume
    tree of the edges (compiled with numba; points taken in a spatial order so that each
    search starts from its neighbour's nearest edge), the sign comes from the nearest edge
    (or, at a vertex, its pseudo-normal); ``contains`` is shapely's prepared
    ``contains_xy``. Validation uses shapely (GEOS).

    Raises
    ------
    ValueError
        One line each for a loop of fewer than 3 vertices, a loop of zero area, a loop that
        intersects itself, a hole outside or crossing the outer loop, overlapping holes.
    """

    def __init__(self, outer, holes=(), names=None):
        import shapely

        if isinstance(holes, np.ndarray) and holes.ndim == 2:
            holes = [holes]
        holes = list(holes)
        if names is not None and (isinstance(names, str) or len(names) != 1 + len(holes)):
            raise ValueError(f"polygon names must have one entry per loop ({1 + len(holes)}: "
                             f"the outer loop, then the holes), got {names!r}")
        given = [None] * (1 + len(holes)) if names is None else list(names)
        raw = [outer, *holes]
        loops, edge_names = [], []
        for i, (loop, nm) in enumerate(zip(raw, given)):
            v, kept = _loop_array(loop, "outer loop" if i == 0 else f"hole {i - 1}",
                                  kept=True)
            loops.append(v)
            edge_names.append(_edge_names(nm, kept, "outer" if i == 0 else f"hole{i}", i))
        names = ["outer loop"] + [f"hole {i}" for i in range(len(loops) - 1)]
        for v, name in zip(loops, names):
            span = float(np.max(v.max(axis=0) - v.min(axis=0)))
            flat = np.linalg.svd(v - v.mean(axis=0), compute_uv=False)[-1]
            if flat <= 1e-12 * span * np.sqrt(len(v)):
                raise ValueError(f"polygon {name} has zero area (its vertices are collinear)")
            ring = shapely.LinearRing(v)
            if not ring.is_simple:
                where = _where(shapely.is_valid_reason(shapely.Polygon(v)))
                raise ValueError(f"polygon {name} intersects itself{where}; a loop's edges "
                                 "must not cross")
        shell = shapely.Polygon(loops[0])
        hole_polys = [shapely.Polygon(h) for h in loops[1:]]
        for i, hp in enumerate(hole_polys):
            if not shell.intersects(hp) or shell.touches(hp):
                c = loops[i + 1][0]
                raise ValueError(f"polygon hole {i} lies outside the outer loop (first vertex "
                                 f"({c[0]:.6g}, {c[1]:.6g})); holes must be inside it")
            if not shell.contains(hp):
                x = shell.boundary.intersection(hp.boundary)
                p = shapely.get_coordinates(x)
                where = f" near ({p[0, 0]:.6g}, {p[0, 1]:.6g})" if len(p) else ""
                raise ValueError(f"polygon hole {i} crosses the outer loop{where}; holes must "
                                 "lie inside it")
        for i in range(len(hole_polys)):
            for j in range(i + 1, len(hole_polys)):
                if hole_polys[i].intersects(hole_polys[j]) and not hole_polys[i].touches(
                        hole_polys[j]):
                    raise ValueError(f"polygon holes {i} and {j} overlap; merge them into one")
        # the domain on the left of every edge: outer counter-clockwise, holes clockwise
        flip = [(_signed_area(v) > 0) != (k == 0) for k, v in enumerate(loops)]
        loops = [v[::-1] if f else v for v, f in zip(loops, flip)]
        # reversed loop: new edge j runs from old vertex m-1-j to m-2-j, i.e. old edge m-2-j
        edge_names = [[e[(len(e) - 2 - j) % len(e)] for j in range(len(e))] if f else e
                      for e, f in zip(edge_names, flip)]
        tag_names = tuple(dict.fromkeys(n for e in edge_names for n in e))
        self._tag_names: tuple[str, ...] = tag_names
        self._edge_tag = np.array([tag_names.index(n) for e in edge_names for n in e],
                                  dtype=np.int16)
        geom = shapely.Polygon(loops[0], loops[1:])
        if not geom.is_valid:
            reason = shapely.is_valid_reason(geom)
            raise ValueError(f"polygon is not a valid domain: {reason}")
        shapely.prepare(geom)
        self._geom = geom
        self.loops: tuple[np.ndarray, ...] = tuple(loops)
        a = np.vstack(loops)
        b = np.vstack([np.roll(v, -1, axis=0) for v in loops])
        self._edges = (a, b)
        self._tree = None

    # -- construction helpers

    @classmethod
    def from_shapely(cls, geom) -> Polygon:
        """A :class:`Polygon` from a shapely ``Polygon`` (a one-part ``MultiPolygon`` too)."""
        import shapely

        if isinstance(geom, shapely.MultiPolygon) and len(geom.geoms) == 1:
            geom = geom.geoms[0]
        if not isinstance(geom, shapely.Polygon) or geom.is_empty:
            parts = len(getattr(geom, "geoms", [])) or 0
            raise ValueError(f"a domain must be one connected polygon, got a "
                             f"{geom.geom_type} of {parts} part(s)")
        return cls(np.asarray(geom.exterior.coords), [np.asarray(r.coords)
                                                      for r in geom.interiors])

    def _other(self, other):
        if isinstance(other, Polygon):
            return other._geom
        if hasattr(other, "to_polygon"):
            return other.to_polygon()._geom
        raise ValueError(f"cannot combine a polygon with {type(other).__name__}")

    def difference(self, other) -> Polygon:
        """This polygon minus ``other`` (a Polygon, or a Disk/Rectangle/Annulus as polygon)."""
        return Polygon.from_shapely(self._geom.difference(self._other(other)))

    def union(self, other) -> Polygon:
        """The union with ``other``; it must be connected."""
        return Polygon.from_shapely(self._geom.union(self._other(other)))

    def __sub__(self, other) -> Polygon:
        return self.difference(other)

    def __or__(self, other) -> Polygon:
        return self.union(other)

    def to_polygon(self) -> Polygon:
        return self

    @property
    def outer(self) -> np.ndarray:
        return self.loops[0]

    @property
    def holes(self) -> tuple[np.ndarray, ...]:
        return self.loops[1:]

    def __repr__(self) -> str:
        nv = sum(len(v) for v in self.loops)
        return f"Polygon({nv} vertices, {len(self.loops) - 1} hole(s), bounds={self.bounds})"

    # -- the Domain protocol

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        return tuple(float(v) for v in self._geom.bounds)

    @property
    def area(self) -> float:
        return float(self._geom.area)

    @property
    def perimeter(self) -> float:
        a, b = self._edges
        return float(np.hypot(*(b - a).T).sum())

    def _nearest(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Unsigned distance to ∂D, the nearest point of ∂D, and ±1 for inside/outside."""
        return self._nearest_edges(points)[:3]

    def _nearest_edges(self, points: np.ndarray):
        """:meth:`_nearest` and the nearest edge (an index into ``self._edges``)."""
        p = _points(points)
        if self._tree is None:
            a, b = self._edges
            perm, lo, hi, left, right, start, end = _build_tree(a, b)
            # the edges before and after each edge in its loop, in tree order
            sizes = [len(v) for v in self.loops]
            first = np.repeat(np.cumsum([0, *sizes[:-1]]), sizes)
            k = np.arange(len(a))
            size = np.repeat(sizes, sizes)
            prv_e = first + (k - first - 1) % size
            nxt_e = first + (k - first + 1) % size
            where = np.empty_like(perm)
            where[perm] = np.arange(len(perm))
            self._perm = perm
            a, b = a[perm], b[perm]
            self._tree = (np.ascontiguousarray(a[:, 0]), np.ascontiguousarray(a[:, 1]),
                          np.ascontiguousarray(b[:, 0]), np.ascontiguousarray(b[:, 1]),
                          where[prv_e[perm]], where[nxt_e[perm]],
                          lo, hi, left, right, start, end)
        n = len(p)
        dist, qx, qy, sign = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
        seg = np.zeros(n, dtype=np.int64)
        if n:
            _nearest_kernel()(np.ascontiguousarray(p[:, 0]), np.ascontiguousarray(p[:, 1]),
                              _spatial_order(p, self.bounds), *self._tree, dist, qx, qy, sign,
                              seg)
        return dist, np.column_stack([qx, qy]), sign, self._perm[seg]

    def contains(self, points: np.ndarray) -> np.ndarray:
        """True for points strictly inside D."""
        import shapely

        p = _points(points)
        return shapely.contains_xy(self._geom, p[:, 0], p[:, 1])

    def distance(self, points: np.ndarray) -> np.ndarray:
        d, _, sign = self._nearest(points)
        return sign * d

    def project(self, points: np.ndarray) -> np.ndarray:
        return self._nearest(points)[1]

    def boundary_points(self, spacing: float) -> np.ndarray:
        return self.boundary_block(spacing)

    def boundary_tags(self) -> tuple[str, ...]:
        return self._tag_names

    @property
    def edge_tags(self) -> tuple[np.ndarray, ...]:
        """The tag id of every edge, per loop (edge i from vertex i to vertex i + 1)."""
        sizes = np.cumsum([0] + [len(v) for v in self.loops])
        return tuple(self._edge_tag[a:b] for a, b in zip(sizes[:-1], sizes[1:]))

    def boundary_info(self, points: np.ndarray) -> BoundaryInfo:
        """Tag and normal of the nearest edge; at a vertex the corner rule of
        :func:`boundary_info` (the leaving edge's tag, the bisector normal)."""
        p = _points(points)
        m = len(p)
        if m == 0:
            return BoundaryInfo(np.zeros(0, dtype=np.int16), np.zeros(0, dtype=np.int16),
                                np.zeros((0, 2)))
        _, _, _, edge = self._nearest_edges(p)
        a, b = self._edges
        sizes = [len(v) for v in self.loops]
        first = np.repeat(np.cumsum([0, *sizes[:-1]]), sizes)
        size = np.repeat(sizes, sizes)
        k = np.arange(len(a))
        nxt = first + (k - first + 1) % size
        prv = first + (k - first - 1) % size
        e = b - a
        out = _unit(np.column_stack([e[:, 1], -e[:, 0]]))  # the domain is left of a→b
        tol = _tolerance(self)
        at_start = np.linalg.norm(p - a[edge], axis=1) <= tol
        at_end = ~at_start & (np.linalg.norm(p - b[edge], axis=1) <= tol)
        leave = np.where(at_end, nxt[edge], edge)  # the edge that leaves the vertex
        vertex = at_start | at_end
        arrive = prv[leave]
        tags = self._edge_tag[leave]
        other = self._edge_tag[arrive]
        corner = np.where(vertex & (other != tags), other, -1).astype(np.int16)
        normals = np.where(vertex[:, None], _unit(out[leave] + out[arrive]), out[edge])
        return BoundaryInfo(tags.astype(np.int16), corner, normals)

    def boundary_count(self, spacing: float) -> int:
        return sum(int(_loop_runs(v, _spacing(spacing))[2].sum()) for v in self.loops)

    def boundary_block(self, spacing: float, start: int = 0, stop: int | None = None
                       ) -> np.ndarray:
        """The loops' points in loop order (outer first), or the points [start, stop)."""
        _spacing(spacing)
        runs = [_loop_runs(v, spacing) for v in self.loops]
        counts = [int(r[2].sum()) for r in runs]
        k = _block(sum(counts), start, stop)
        first = np.concatenate([[0], np.cumsum(counts)])
        out = [_loop_points(v, run, k[(k >= a) & (k < b)] - a)
               for v, run, a, b in zip(self.loops, runs, first[:-1], first[1:])]
        return np.vstack(out) if out else np.empty((0, 2))


def _loop_runs(v: np.ndarray, spacing: float):
    """A closed loop split at its corners into runs of equal arc-length steps: the arc
    length at each vertex, each run's start and length, and its number of points."""
    e_in = v - np.roll(v, 1, axis=0)
    e_out = np.roll(v, -1, axis=0) - v
    turn = np.arctan2(e_in[:, 0] * e_out[:, 1] - e_in[:, 1] * e_out[:, 0],
                      np.einsum("ij,ij->i", e_in, e_out))
    corners = np.flatnonzero(np.abs(turn) > _CORNER_ANGLE)
    seg = np.hypot(e_out[:, 0], e_out[:, 1])
    s = np.concatenate([[0.0], np.cumsum(seg)])  # arc length at vertex k; s[-1] = perimeter
    total = s[-1]
    if len(corners) == 0:  # one run round the loop, at least a triangle
        starts, lengths = np.zeros(1), np.array([total])
        counts = np.array([max(3, round(total / spacing))])
    else:
        starts = s[corners]
        lengths = np.diff(np.append(starts, starts[0] + total))
        counts = np.array([max(1, round(L / spacing)) for L in lengths])
    return s, (starts, lengths), counts


def _loop_points(v: np.ndarray, runs, k: np.ndarray) -> np.ndarray:
    """The points ``k`` (indices along the loop) of :func:`_loop_runs`' equal steps."""
    s, (starts, lengths), counts = runs
    total = s[-1]
    ends = np.cumsum(counts)
    run = np.searchsorted(ends, k, side="right")
    i = k - (ends - counts)[run]
    pos = np.mod(starts[run] + lengths[run] * i / counts[run], total)
    closed = np.vstack([v, v[:1]])
    return np.column_stack([np.interp(pos, s, closed[:, 0]), np.interp(pos, s, closed[:, 1])])


#: The L shape's edges, counter-clockwise from (−s, −s): y = −s, the re-entrant corner's
#: vertical edge x = 0 (y < 0) and horizontal edge y = 0 (x > 0), x = s, y = s, x = −s.
LSHAPE_TAGS = ("bottom", "inner_vertical", "inner_horizontal", "right", "top", "left")


def LShape(size: float = 1.0) -> Polygon:
    """The L-shaped domain (−s, s)² minus [0, s) × (−s, 0]: the re-entrant corner at the
    origin (the NIST/hp-FEM corner-singularity benchmark with s = 1). Its six edges are
    tagged :data:`LSHAPE_TAGS`."""
    s = float(size)
    if not (np.isfinite(s) and s > 0):
        raise ValueError(f"L-shape size must be a positive number, got {size!r}")
    return Polygon([(-s, -s), (0.0, -s), (0.0, 0.0), (s, 0.0), (s, s), (-s, s)],
                   names=[LSHAPE_TAGS])


# ---------------------------------------------------------------------------- specs

#: The accepted ``--domain`` forms, with an example each.
DOMAIN_SPECS = (
    ("square", "square", "the unit square (default)"),
    ("rectangle:x0,y0,x1,y1", "rectangle:0,0,2,1", "an axis-aligned rectangle"),
    ("disk:cx,cy,r", "disk:0,0,1", "a disk"),
    ("annulus:cx,cy,r0,r1", "annulus:0,0,0.3,1", "a ring"),
    ("lshape", "lshape", "(−1, 1)² minus [0, 1) × (−1, 0]"),
    ("polygon:FILE", "polygon:plate.txt", "x y per line, a blank line between loops"),
    ("mesh:FILE", "mesh:plate.msh", "the boundary of a 2D mesh meshio reads"),
)


def _spec_error(spec: str, why: str = "") -> ValueError:
    forms = ", ".join(s for s, _, _ in DOMAIN_SPECS)
    return ValueError(f"domain {spec!r}{': ' + why if why else ''}; accepted forms: {forms}")


def domain_from_spec(spec: str) -> Domain:
    """A domain from a command-line spec such as ``disk:0,0,1`` (see :data:`DOMAIN_SPECS`).

    Raises
    ------
    ValueError
        One line naming the spec and the accepted forms; a file that cannot be read gives
        the reader's one-line error.
    """
    if not isinstance(spec, str) or not spec.strip():
        raise _spec_error(str(spec), "empty")
    kind, _, rest = spec.strip().partition(":")
    kind = kind.lower()
    if kind in ("square", "lshape"):
        if rest:
            raise _spec_error(spec, f"{kind} takes no parameters")
        return UnitSquare() if kind == "square" else LShape()
    if kind in ("polygon", "mesh"):
        if not rest:
            raise _spec_error(spec, f"{kind} needs a file name")
        from sphpetsc.geometry import readers as geometry_io

        return (geometry_io.read_polygon_file(rest) if kind == "polygon"
                else geometry_io.read_mesh_geometry(rest))
    want = {"rectangle": (4, Rectangle), "disk": (3, Disk), "annulus": (4, Annulus)}
    if kind not in want:
        raise _spec_error(spec, f"unknown kind {kind!r}")
    n, cls = want[kind]
    try:
        vals = [float(s) for s in rest.split(",")] if rest else []
    except ValueError:
        raise _spec_error(spec, f"{kind} needs {n} comma-separated numbers") from None
    if len(vals) != n:
        raise _spec_error(spec, f"{kind} needs {n} comma-separated numbers, got {len(vals)}")
    try:
        return cls(*vals)
    except ValueError as exc:
        raise _spec_error(spec, str(exc)) from None
