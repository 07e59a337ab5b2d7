"""Closed triangulated surfaces as 3D domains: STL/OBJ (meshio) and gmsh surface meshes.

:class:`SurfaceMesh` answers the protocol of :mod:`sphpetsc.geometry.solids` (``dim``,
``bounds``, ``volume``, ``surface_area``, ``distance`` (positive inside), ``inside``,
``project``, ``boundary_sample`` / ``boundary_count`` / ``boundary_block``, ``tags``).

Queries (our own numba code, :mod:`sphpetsc.geometry.bvh_kernels`;
docs/results/surface_queries/surface_queries.md measures it against libigl, VTK and
trimesh): a bounding-volume hierarchy over the triangles (median splits along the longest
axis, leaves of 4), and for each query the nearest triangle by a
depth-first search that visits the nearer child first and starts from the previous
query's nearest triangle (queries are taken in Morton order, so that bound is tight).
The closest point on a triangle is Ericson's region test (Real-Time Collision Detection
§5.1.5), which also says whether it lies on the face, an edge or a vertex. The sign is
that of (p − q)·n with n the angle-weighted pseudonormal of that feature (Bærentzen &
Aanæs 2005): exact for a closed, consistently oriented surface whatever the query's
position, including the near-degenerate ones right above an edge or a vertex, where a
face normal or a ray test would be ambiguous. So ``inside`` needs no ray test and no tie
rule: it is the sign of the distance, and a point on the surface (distance 0) is not
inside.

Checks at construction (each one ValueError line): fewer than 4 triangles, degenerate
(zero-area) triangles, an open surface (an edge not shared by exactly two triangles),
inconsistent orientation (an edge traversed twice the same way), a self-intersecting
surface (two triangles that do not share a vertex and cross: every candidate pair of
the BVH by the segment–triangle test), several disconnected shells are allowed. A surface
whose normals all point inward (negative enclosed volume) is *repaired*: the triangles
are flipped and ``repaired`` says so.

Boundary particles: area-weighted random points on the triangles (seeded), thinned in
one pass so that no two are closer than 0.72 × spacing (a grid hash), which leaves about
one point per spacing² of area; each keeps its triangle's normal and tag. Tags: gmsh
physical surface names (``$PhysicalNames`` of dimension 2), else ``boundary``; ``all``.
"""

from __future__ import annotations

import warnings

import numpy as np

from sphpetsc.geometry.bvh import build_bvh
from sphpetsc.geometry.bvh_kernels import LEAF, kernels, morton_keys
from sphpetsc.geometry.protocol import BoundaryInfo, block_indices, unit_rows
from sphpetsc.geometry.solids_core import BoundarySample, Solid

__all__ = ["SurfaceMesh", "read_surface", "torus"]

_THIN = 0.72  # the sample's minimum distance / spacing: about one point per spacing²
_OVERSAMPLE = 6.0  # candidates per spacing² of area before the thinning


# ---------------------------------------------------------------------------- the mesh


class SurfaceMesh(Solid):
    """The region enclosed by a closed triangulated surface.

    Parameters
    ----------
    vertices : array_like (nv, 3)
    faces : array_like (nf, 3)
        Triangles as vertex indices, either orientation (a surface whose triangles all
        face inward is flipped: ``repaired``).
    face_tags : array_like of str (nf,), optional
        A tag per triangle (gmsh physical surface names); default ``boundary``.
    check_intersections : bool
        Run the self-intersection test (O(nf log nf); on by default).

    Raises
    ------
    ValueError
        One line for: too few or degenerate triangles, an open surface, inconsistent
        orientation, a self-intersecting surface.
    """

    def __init__(self, vertices, faces, face_tags=None, check_intersections: bool = True,
                 name: str = "surface"):
        v = np.ascontiguousarray(vertices, dtype=float)
        f = np.ascontiguousarray(faces, dtype=np.int64)
        self.name = name
        if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3:
            raise ValueError(f"{name}: a surface needs vertices (n, 3) and triangles (m, 3), "
                             f"got {v.shape} and {f.shape}")
        if not np.all(np.isfinite(v)):
            raise ValueError(f"{name}: vertices with NaN or infinite coordinates")
        if len(f) < 4 or f.min() < 0 or f.max() >= len(v):
            raise ValueError(f"{name}: a closed surface needs at least 4 triangles with "
                             f"valid vertex indices, got {len(f)}")
        # merge coincident vertices (STL stores every triangle's corners separately)
        v, inv = np.unique(v, axis=0, return_inverse=True)
        f = inv.reshape(-1)[f]
        tri = v[f]
        cr = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        area2 = np.linalg.norm(cr, axis=1)
        span = float(np.max(v.max(axis=0) - v.min(axis=0)))
        bad = np.flatnonzero(area2 <= 1e-14 * span * span)
        if len(bad):
            c = tri[bad[0]].mean(axis=0)
            raise ValueError(f"{name}: {len(bad)} degenerate (zero-area) triangle(s), the "
                             f"first near ({c[0]:.6g}, {c[1]:.6g}, {c[2]:.6g})")
        # edges: each undirected edge must be used by exactly two triangles, once each way
        e = np.stack([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]], axis=1).reshape(-1, 2)
        key = np.sort(e, axis=1)
        uniq, einv, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
        einv = einv.reshape(-1)
        if np.any(counts != 2):
            k = int(np.flatnonzero(counts != 2)[0])
            p = v[uniq[k]].mean(axis=0)
            what = "open (an edge with one triangle)" if counts[k] == 1 else \
                "not a manifold (an edge shared by more than two triangles)"
            raise ValueError(f"{name}: the surface is {what} near ({p[0]:.6g}, {p[1]:.6g}, "
                             f"{p[2]:.6g}); a domain needs a closed, watertight surface")
        forward = e[:, 0] < e[:, 1]
        fw = np.bincount(einv, weights=forward, minlength=len(uniq))
        if np.any(fw != 1):
            k = int(np.flatnonzero(fw != 1)[0])
            p = v[uniq[k]].mean(axis=0)
            raise ValueError(f"{name}: inconsistent orientation: two triangles traverse the "
                             f"edge near ({p[0]:.6g}, {p[1]:.6g}, {p[2]:.6g}) the same way; "
                             "orient the surface consistently")
        volume = float(np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum()
                       / 6.0)
        self.repaired = False
        if volume < 0:  # every normal points inward: flip the triangles
            f = f[:, [0, 2, 1]]
            tri = v[f]
            cr = -cr
            volume = -volume
            self.repaired = True
            warnings.warn(f"{name}: the surface's triangles faced inward; flipped them so "
                          "that the normals point out of the domain", stacklevel=2)
            e = np.stack([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]], axis=1).reshape(-1, 2)
            einv = np.unique(np.sort(e, axis=1), axis=0, return_inverse=True)[1].reshape(-1)
        self.vertices, self.faces = v, f
        self._tri = np.ascontiguousarray(tri)
        self._volume = volume
        self._area = float(area2.sum() / 2.0)
        self.face_areas = area2 / 2.0
        fn = unit_rows(cr)
        self.face_normals = fn
        # pseudonormals: edges (sum of the two faces), vertices (angle-weighted)
        enorm = np.zeros((len(uniq), 3))
        np.add.at(enorm, einv, np.repeat(fn, 3, axis=0))
        vnorm = np.zeros((len(v), 3))
        for j in range(3):
            a = tri[:, (j + 1) % 3] - tri[:, j]
            b = tri[:, (j + 2) % 3] - tri[:, j]
            ang = np.arctan2(np.linalg.norm(np.cross(a, b), axis=1), np.einsum("ij,ij->i", a, b))
            np.add.at(vnorm, f[:, j], ang[:, None] * fn)
        self._enorm, self._vnorm = enorm, vnorm
        self._fedge = np.ascontiguousarray(einv.reshape(-1, 3))
        tlo, thi = tri.min(axis=1), tri.max(axis=1)
        self._bvh = build_bvh(tlo, thi, tri.mean(axis=1), LEAF)
        self._tlo, self._thi = tlo, thi
        self.face_tags = (np.full(len(f), "boundary", dtype=object) if face_tags is None
                          else np.asarray(face_tags, dtype=object))
        if len(self.face_tags) != len(f):
            raise ValueError(f"{name}: face_tags needs one tag per triangle")
        self._tag_owners(einv)
        if check_intersections:
            self._check_intersections()

    def _tag_owners(self, einv: np.ndarray) -> None:
        """Per triangle, edge and vertex: the tag that owns it (the first in tag order
        among its triangles' tags), the corner tag (the second, or −1) and the normal
        (the triangle's; the sum of the two triangles' at an edge; area-weighted at a
        vertex)."""
        names = self.boundary_tags()
        tid = np.array([names.index(str(t)) for t in self.face_tags], dtype=np.int64)
        nt = len(names)
        slot_face = np.repeat(np.arange(len(self.faces)), 3)

        def owners(group: np.ndarray, faces: np.ndarray, m: int):
            first = np.full(m, nt)
            np.minimum.at(first, group, tid[faces])
            other = np.where(tid[faces] != first[group], tid[faces], nt)
            second = np.full(m, nt)
            np.minimum.at(second, group, other)
            return first, np.where(second < nt, second, -1)

        self._edge_tag = owners(einv, slot_face, len(self._enorm))
        self._vert_tag = owners(self.faces.reshape(-1), slot_face, len(self.vertices))
        self._face_tag = tid
        area_n = np.zeros((len(self.vertices), 3))  # Σ area · n = Σ cross / 2
        np.add.at(area_n, self.faces.reshape(-1),
                  np.repeat(self.face_normals * self.face_areas[:, None], 3, axis=0))
        self.vertex_normals = unit_rows(area_n)

    def _check_intersections(self) -> None:
        perm, lo, hi, left, right, start, end = self._bvh
        a, b = kernels()["crossing"](self._tri, self.faces, self._tlo, self._thi, lo, hi,
                                      left, right, start, end, perm)
        if a >= 0:
            p = self._tri[a].mean(axis=0)
            raise ValueError(f"{self.name}: the surface intersects itself (triangles {a} and "
                             f"{b}, near ({p[0]:.6g}, {p[1]:.6g}, {p[2]:.6g}))")

    # -- the protocol

    @property
    def bounds(self) -> tuple[float, ...]:
        return (*self.vertices.min(axis=0), *self.vertices.max(axis=0))

    @property
    def volume(self) -> float:
        return self._volume

    @property
    def surface_area(self) -> float:
        return self._area

    def tags(self) -> tuple[str, ...]:
        return (*dict.fromkeys(str(t) for t in self.face_tags), "all")

    def nearest(self, points) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(unsigned distance, closest point, triangle, sign +1 inside / −1 outside)."""
        p = np.ascontiguousarray(np.asarray(points, dtype=float).reshape(-1, 3))
        n = len(p)
        dist, q = np.empty(n), np.empty((n, 3))
        face, sign = np.empty(n, dtype=np.int64), np.empty(n)
        if n:
            lo, hi = np.array(self.bounds[:3]), np.array(self.bounds[3:])
            order = np.argsort(morton_keys(p, np.minimum(p.min(axis=0), lo),
                                       np.maximum(p.max(axis=0), hi)), kind="stable")
            perm, blo, bhi, left, right, start, end = self._bvh
            kernels()["nearest"](p, order, self._tri, self.faces, blo, bhi, left, right,
                                  start, end, perm, self.face_normals, self._enorm,
                                  self._vnorm, self._fedge, dist, q, face, sign)
        return dist, q, face, sign

    def distance(self, points) -> np.ndarray:
        d, _, _, s = self.nearest(points)
        return np.where(d > 0, s * d, 0.0)

    def project(self, points) -> np.ndarray:
        return self.nearest(points)[1]

    def boundary_info(self, points) -> BoundaryInfo:
        """Tags and outward unit normals of points on the surface: the nearest triangle's
        tag and normal; within a relative 1e-9 of an edge or a vertex, the first tag (in
        tag order) of the triangles that meet there, the second as corner tag, and the
        normal of the edge (normalised sum of its two triangles') or of the vertex
        (area-weighted mean of its triangles')."""
        p = np.asarray(points, dtype=float).reshape(-1, 3)
        _, q, face, _ = self.nearest(p)
        tol = self.tolerance
        tri = self._tri[face]
        tag = self._face_tag[face].copy()
        corner = np.full(len(p), -1, dtype=np.int64)
        nrm = self.face_normals[face].copy()
        # edges (j: the edge from corner j to j + 1), then vertices, which override them
        for j in range(3):
            a, b = tri[:, j], tri[:, (j + 1) % 3]
            ab = b - a
            off = np.linalg.norm(np.cross(q - a, ab), axis=1) / np.linalg.norm(ab, axis=1)
            at = np.flatnonzero(off <= tol)
            e = self._fedge[face[at], j]
            tag[at], corner[at] = self._edge_tag[0][e], self._edge_tag[1][e]
            nrm[at] = unit_rows(self._enorm[e])
        for j in range(3):
            at = np.flatnonzero(np.linalg.norm(q - tri[:, j], axis=1) <= tol)
            v = self.faces[face[at], j]
            tag[at], corner[at] = self._vert_tag[0][v], self._vert_tag[1][v]
            nrm[at] = self.vertex_normals[v]
        return BoundaryInfo(tag.astype(np.int16), corner.astype(np.int16), nrm)

    def boundary_count(self, spacing: float) -> int:
        return len(self._sample_points(spacing))

    def boundary_block(self, spacing: float, start: int = 0, stop: int | None = None
                       ) -> np.ndarray:
        pts = self._sample_points(spacing)
        return pts[block_indices(len(pts), start, stop)]

    def boundary_sample(self, spacing: float, seed: int = 0) -> BoundarySample:
        """Area-weighted points on the triangles, thinned to a minimum distance of
        0.72 × ``spacing`` (module docstring), tagged and oriented by
        :meth:`boundary_info`."""
        return self.tagged_sample(self._sample_points(spacing, seed))

    def _sample_points(self, spacing: float, seed: int = 0) -> np.ndarray:
        if not (np.isfinite(spacing) and spacing > 0):
            raise ValueError(f"boundary spacing must be positive, got {spacing!r}")
        rng = np.random.default_rng([seed, 7])
        ncand = max(16, int(np.ceil(_OVERSAMPLE * self._area / spacing**2)))
        cum = np.cumsum(self.face_areas)
        tri_id = np.minimum(np.searchsorted(cum, rng.random(ncand) * cum[-1]), len(cum) - 1)
        r1, r2 = rng.random(ncand), rng.random(ncand)
        s1 = np.sqrt(r1)  # uniform on a triangle: (1 − √r1) a + √r1 (1 − r2) b + √r1 r2 c
        t = self._tri[tri_id]
        cand = ((1 - s1)[:, None] * t[:, 0] + (s1 * (1 - r2))[:, None] * t[:, 1]
                + (s1 * r2)[:, None] * t[:, 2])
        # the vertices first, so that corners and sharp edges keep a particle
        cand = np.vstack([self.vertices, cand]) if len(self.vertices) * spacing**2 < \
            2 * self._area else cand
        r = _THIN * spacing
        lo = cand.min(axis=0)
        dims = np.maximum(1, np.ceil((cand.max(axis=0) - lo) / r).astype(np.int64) + 1)
        keep = kernels()["thin"](np.ascontiguousarray(cand), r, r * r, lo, dims)
        return cand[keep]


def read_surface(path: str, check_intersections: bool = True) -> SurfaceMesh:
    """A :class:`SurfaceMesh` from a file meshio reads (STL, OBJ, gmsh ``.msh``, …).

    gmsh physical surfaces (``$PhysicalNames`` of dimension 2) become the triangles' tags.

    Raises
    ------
    ValueError
        One line: unreadable file, no triangles, or the surface checks of
        :class:`SurfaceMesh`.
    """
    import meshio

    try:
        mesh = meshio.read(path)
    except Exception as exc:  # meshio raises many types; the user needs one line
        raise ValueError(f"cannot read surface {path!r}: {exc}") from None
    faces, tags = [], []
    names = {int(v[0]): k for k, v in (mesh.field_data or {}).items()
             if len(v) > 1 and int(v[1]) == 2}
    phys = mesh.cell_data.get("gmsh:physical")
    for b, block in enumerate(mesh.cells):
        if block.type != "triangle":
            continue
        faces.append(block.data)
        if phys is not None and names:
            tags.append([names.get(int(t), f"surface{int(t)}") for t in phys[b]])
        else:
            tags.append(["boundary"] * len(block.data))
    if not faces:
        raise ValueError(f"surface {path!r} has no triangles")
    return SurfaceMesh(mesh.points[:, :3], np.vstack(faces),
                       np.concatenate([np.asarray(t, dtype=object) for t in tags]),
                       check_intersections=check_intersections, name=path)


def torus(major: float = 1.0, minor: float = 0.35, nu: int = 400, nv: int = 125
          ) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and outward triangles of a torus about the z axis: nu × nv quads split in
    two (2·nu·nv triangles), for tests and benchmarks."""
    u = 2 * np.pi * np.arange(nu) / nu
    v = 2 * np.pi * np.arange(nv) / nv
    uu, vv = np.meshgrid(u, v, indexing="ij")
    ring = major + minor * np.cos(vv)
    pts = np.column_stack([(ring * np.cos(uu)).ravel(), (ring * np.sin(uu)).ravel(),
                           (minor * np.sin(vv)).ravel()])
    i, j = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
    a = (i * nv + j).ravel()
    b = (((i + 1) % nu) * nv + j).ravel()
    c = (((i + 1) % nu) * nv + (j + 1) % nv).ravel()
    d = (i * nv + (j + 1) % nv).ravel()
    return pts, np.vstack([np.column_stack([a, b, c]), np.column_stack([a, c, d])])
