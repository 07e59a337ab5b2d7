"""Polygons with holes: straight-edged loops, their boundary tags per loop or per edge, and
their queries (distance, projection, boundary sampling, tags and normals); set operations
(``-``, ``|``) through shapely; the L shape.

Loops are kept with the domain on their left (outer counter-clockwise, holes clockwise),
which is what the corner rule of :func:`~sphpetsc.geometry.protocol.boundary_info` walks.
"""

from __future__ import annotations

import numpy as np

from sphpetsc.geometry.protocol import (
    BoundaryInfo,
    block_indices,
    check_spacing,
    check_tag_name,
    unit_rows,
    vertex_tolerance,
)
from sphpetsc.geometry.segments import SegmentTree

__all__ = ["LSHAPE_TAGS", "LShape", "Polygon", "signed_area"]

_CORNER_ANGLE = np.deg2rad(10.0)  # a vertex turning more than this keeps a boundary particle


def _points(points: np.ndarray) -> np.ndarray:
    return np.asarray(points, dtype=float).reshape(-1, 2)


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


def signed_area(v: np.ndarray) -> float:
    """The signed area of the loop of vertices ``v`` (k, 2): positive counter-clockwise."""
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
        flip = [(signed_area(v) > 0) != (k == 0) for k, v in enumerate(loops)]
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
        if self._tree is None:
            self._tree = SegmentTree(*self._edges, *self._neighbour_edges())
        return self._tree.nearest(_points(points), self.bounds)

    def _neighbour_edges(self) -> tuple[np.ndarray, np.ndarray]:
        """The edge before and the edge after each edge in its loop."""
        sizes = [len(v) for v in self.loops]
        first = np.repeat(np.cumsum([0, *sizes[:-1]]), sizes)
        k = np.arange(len(self._edges[0]))
        size = np.repeat(sizes, sizes)
        return first + (k - first - 1) % size, first + (k - first + 1) % size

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
        prv, nxt = self._neighbour_edges()
        e = b - a
        out = unit_rows(np.column_stack([e[:, 1], -e[:, 0]]))  # the domain is left of a→b
        tol = vertex_tolerance(self)
        at_start = np.linalg.norm(p - a[edge], axis=1) <= tol
        at_end = ~at_start & (np.linalg.norm(p - b[edge], axis=1) <= tol)
        leave = np.where(at_end, nxt[edge], edge)  # the edge that leaves the vertex
        vertex = at_start | at_end
        arrive = prv[leave]
        tags = self._edge_tag[leave]
        other = self._edge_tag[arrive]
        corner = np.where(vertex & (other != tags), other, -1).astype(np.int16)
        normals = np.where(vertex[:, None], unit_rows(out[leave] + out[arrive]), out[edge])
        return BoundaryInfo(tags.astype(np.int16), corner, normals)

    def boundary_count(self, spacing: float) -> int:
        return sum(int(_loop_runs(v, check_spacing(spacing))[2].sum()) for v in self.loops)

    def boundary_block(self, spacing: float, start: int = 0, stop: int | None = None
                       ) -> np.ndarray:
        """The loops' points in loop order (outer first), or the points [start, stop)."""
        check_spacing(spacing)
        runs = [_loop_runs(v, spacing) for v in self.loops]
        counts = [int(r[2].sum()) for r in runs]
        k = block_indices(sum(counts), start, stop)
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

