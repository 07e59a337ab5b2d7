"""The parallel layer: partition along a space-filling curve, halo exchange, numbering.

Only this module (with :mod:`sphpetsc.petsc.solver` and :mod:`sphpetsc.io.output`) knows MPI; the
communicator is always passed in.

Partition
    Every particle gets a Morton (Z-order) key of its position, quantised to 2²¹ cells per
    axis of the domain's box. Particles are sorted globally by (key, global id) with a
    sample sort, then split into contiguous, equal-count pieces. The result does not depend
    on the number of ranks, only the cut points do: the PETSc numbering of the unknowns is
    the position of a particle among the interior particles in that order, so the matrix
    follows the curve (good for BoomerAMG) and is rank-count independent.
Halo
    Each rank's piece is a contiguous key range, i.e. a union of at most ~2·3·21 aligned
    quadtree boxes. Ranks exchange their key ranges (2 numbers each) and a radius R; each
    rank sends every other rank the particles within that rank's R of its boxes. That is
    all a rank holds globally: O(ranks) numbers, nothing that grows with N.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sphpetsc.neighbours import morton
from sphpetsc.neighbours.morton import compact_bits, default_bits
from sphpetsc.particles.container import Particles

__all__ = [
    "LocalParticles",
    "exchange_halo",
    "morton_keys",
    "partition",
]

def morton_keys(points: np.ndarray, bounds: tuple[float, ...]) -> np.ndarray:
    """The partition's Z-order keys (uint64) of points (n, d), d = 2 or 3, in the box
    ``bounds`` (:func:`sphpetsc.neighbours.morton.morton_keys`: 21 bits per axis in 2D, 17
    in 3D)."""
    d = np.shape(points)[1] if np.ndim(points) == 2 else 0
    if d not in (2, 3):
        raise ValueError(f"Morton keys need points in 2 or 3 dimensions, got {d}")
    return morton.morton_keys(points, bounds)


def key_range_boxes(kmin: int, kmax: int, bounds, d: int = 2) -> np.ndarray:
    """Aligned quadtree (octree in 3D) boxes (k, 2d: lower corner, upper corner) whose
    union covers the cells of keys kmin … kmax (inclusive)."""
    bits = default_bits(d)
    b = np.asarray(bounds, dtype=float)
    lo0, side = b[:d], float(np.max(b[d:2 * d] - b[:d]))  # the cube of morton_keys
    cell = side / (1 << bits)
    boxes = []
    lo, hi = int(kmin), int(kmax) + 1
    while lo < hi:
        # largest aligned block of (2^d)^l keys starting at lo that fits in [lo, hi)
        level = 0
        while level < bits:
            size = 1 << (d * (level + 1))
            if lo % size or lo + size > hi:
                break
            level += 1
        size = 1 << (d * level)
        corner = [lo0[j] + int(compact_bits(np.array([lo >> j], dtype=np.uint64), d,
                                            bits)[0]) * cell
                  for j in range(d)]
        w = cell * (1 << level)
        boxes.append((*corner, *(c + w for c in corner)))
        lo += size
    return np.array(boxes, dtype=float).reshape(-1, 2 * d)


def _box_distance(points: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    """Distance from each point (n, d) to the union of boxes (k, 2d)."""
    d = points.shape[1]
    best = np.full(len(points), np.inf)
    zero = np.zeros(len(points))
    for bx in boxes:
        gap = [np.maximum.reduce([bx[j] - points[:, j], zero, points[:, j] - bx[d + j]])
               for j in range(d)]
        np.minimum(best, np.sqrt(sum(g * g for g in gap)), out=best)
    return best


def _alltoallv(comm, rows: np.ndarray, dest: np.ndarray, size: int) -> np.ndarray:
    """Send row k of ``rows`` (n, c float64) to rank dest[k]; return the rows received,
    ordered by source rank (and by original order within a source)."""
    from mpi4py import MPI

    ncol = rows.shape[1]
    order = np.argsort(dest, kind="stable")
    send = np.ascontiguousarray(rows[order])
    scount = np.bincount(dest, minlength=size).astype(np.int64)
    rcount = np.empty(size, dtype=np.int64)
    comm.Alltoall(scount, rcount)
    recv = np.empty((int(rcount.sum()), ncol))
    sdisp = np.concatenate([[0], np.cumsum(scount)[:-1]]) * ncol
    rdisp = np.concatenate([[0], np.cumsum(rcount)[:-1]]) * ncol
    comm.Alltoallv([send, (scount * ncol, sdisp), MPI.DOUBLE],
                   [recv, (rcount * ncol, rdisp), MPI.DOUBLE])
    return recv


def _pack(p: Particles, extra: np.ndarray, tagged: bool, flagged: bool) -> np.ndarray:
    """Rows of float64: the d coordinates, id, boundary, ``extra`` (a key or a PETSc index),
    then, if ``tagged``, tag, corner tag and the d normal components, and if ``flagged``,
    the Dirichlet flag and value. (All exact in float64: ids and keys are below 2^53.)"""
    cols = [p.points, p.ids.astype(float), p.boundary.astype(float), extra.astype(float)]
    if tagged:
        cols += [p.tags.astype(float), p.corner_tags.astype(float), p.normals]
    if flagged:
        cols += [p.dirichlet.astype(float), p.dirichlet_values]
    return np.column_stack(cols) if len(p) else np.zeros((0, _ncols(p.dim, tagged, flagged)))


def _ncols(d: int, tagged: bool, flagged: bool) -> int:
    return d + 3 + (d + 2 if tagged else 0) + (2 if flagged else 0)


def _unpack(data: np.ndarray, like: Particles, d: int, tagged: bool, flagged: bool,
            comm) -> Particles:
    """The :class:`Particles` of rows packed by :func:`_pack` (metadata from ``like``)."""
    opt = {}
    if tagged:
        opt.update(tags=data[:, d + 3].astype(np.int16),
                   corner_tags=data[:, d + 4].astype(np.int16),
                   normals=np.ascontiguousarray(data[:, d + 5:2 * d + 5]))
    if flagged:
        c = 2 * d + 5 if tagged else d + 3
        opt.update(dirichlet=data[:, c] > 0.5, dirichlet_values=data[:, c + 1].copy())
    return Particles(
        points=np.ascontiguousarray(data[:, :d]),
        boundary=data[:, d + 1] > 0.5,
        ids=data[:, d].astype(np.int64),
        spacing=like.spacing,
        n_interior=like.n_interior,
        n_boundary=like.n_boundary,
        layout=like.layout,
        domain=like.domain,
        comm=comm,
        tag_names=like.tag_names,
        **opt,
    )


def _agree_optional(comm, particles: Particles) -> tuple[Particles, bool, bool]:
    """Make the optional arrays the same on every rank (a rank holding a set built by hand
    gets tags from the domain, a rank without Dirichlet flags gets none flagged), so that
    every rank packs the same columns."""
    from sphpetsc.particles.tagging import can_tag

    have = (particles.tags is not None,
            particles.tags is not None or (particles.domain is not None
                                           and can_tag(particles.domain)),
            particles.dirichlet is not None)
    got = comm.allgather(have) if comm.Get_size() > 1 else [have]
    tagged = any(g[0] for g in got) and all(g[1] for g in got)
    flagged = any(g[2] for g in got)
    if tagged and particles.tags is None:
        particles = particles.with_tags()
    if flagged and particles.dirichlet is None:
        from dataclasses import replace

        particles = replace(particles, dirichlet=np.zeros(len(particles), dtype=bool),
                            dirichlet_values=np.full(len(particles), np.nan))
    return particles, tagged, flagged


def partition(comm, particles: Particles, bounds) -> tuple[Particles, np.ndarray]:
    """Redistribute particles (any distribution over ranks) into equal-count pieces that
    are contiguous along the Morton curve, sorted by (key, id) on every rank.

    Returns this rank's particles and their keys.
    """
    size = comm.Get_size()
    d = particles.dim
    particles, tagged, flagged = _agree_optional(comm, particles)
    keys = morton_keys(particles.points, bounds)
    data = _pack(particles, keys, tagged, flagged)
    if size > 1:
        # sample sort: regular samples of the locally sorted keys choose the splitters
        local = np.sort(keys)
        nsamp = 64
        samp = local[np.linspace(0, len(local) - 1, nsamp).astype(int)] if len(local) else local
        allsamp = np.sort(np.concatenate(comm.allgather(samp)))
        if len(allsamp):
            split = allsamp[(np.arange(1, size) * len(allsamp)) // size]
        else:
            split = np.zeros(size - 1, dtype=np.uint64)
        dest = np.searchsorted(split, keys, side="right")
        data = _alltoallv(comm, data, dest, size)
    order = np.lexsort((data[:, d], data[:, d + 2]))  # by (key, id)
    data = data[order]
    if size > 1:
        # exact balance: rank r keeps global positions [T r / p, T (r + 1) / p)
        n = len(data)
        start = comm.exscan(n) or 0
        total = comm.allreduce(n)
        cuts = (np.arange(1, size) * total) // size
        dest = np.searchsorted(cuts, start + np.arange(n), side="right")
        data = _alltoallv(comm, data, dest, size)  # arrives in source order = global order
    out = _unpack(data, particles, d, tagged, flagged, comm)
    return out, data[:, d + 2].astype(np.uint64)


@dataclass
class LocalParticles:
    """One rank's view: its own particles first, then the halo.

    Attributes
    ----------
    particles : Particles
        Own particles (``n_own``), then halo particles.
    n_own : int
    petsc_index : ndarray (n,) int64
        Global row/column of each interior particle in the PETSc numbering; −1 for boundary
        particles.
    own_range : (int, int)
        The PETSc ownership range of this rank's unknowns.
    radius : float
        The halo radius R: every particle within R of an own particle is present.
    """

    particles: Particles
    n_own: int
    petsc_index: np.ndarray
    own_range: tuple[int, int]
    radius: float

    @property
    def own(self) -> Particles:
        return self.particles.take(slice(0, self.n_own))

    @property
    def own_rows(self) -> np.ndarray:
        """Indices of own interior particles, in PETSc order."""
        return np.flatnonzero(~self.particles.boundary[: self.n_own])


def number_unknowns(comm, own: Particles) -> tuple[np.ndarray, tuple[int, int]]:
    """PETSc indices of own interior particles: their position in the global curve order."""
    nint = int(np.count_nonzero(~own.boundary))
    start = comm.exscan(nint) or 0
    idx = np.full(len(own), -1, dtype=np.int64)
    idx[~own.boundary] = start + np.arange(nint)
    return idx, (start, start + nint)


def exchange_halo(comm, own: Particles, keys: np.ndarray, petsc_index: np.ndarray,
                  own_range: tuple[int, int], radius: float, bounds,
                  cover: np.ndarray | None = None) -> LocalParticles:
    """Gather from the other ranks every particle within ``radius`` of this rank's piece.

    ``radius`` may differ between ranks; each rank is sent what its own radius asks for.
    ``cover`` (boxes (k, 2d) whose union holds every own particle; every rank passes it or
    none does) replaces the boxes of the key range [min(keys), max(keys)]: particles that
    moved out of their rank's key range (LinearSystem.update_positions) are covered by a
    few small boxes instead of a key range that would span the curve.
    """
    size, rank = comm.Get_size(), comm.Get_rank()
    if size == 1:
        return LocalParticles(own, len(own), petsc_index, own_range, float(radius))
    if cover is not None:
        kr = (np.asarray(cover, dtype=float), float(radius)) if len(own) else None
    elif len(keys):
        kr = (int(keys.min()), int(keys.max()), float(radius))
    else:
        kr = None
    ranges = comm.allgather(kr)
    dest_list, rows_list = [], []
    for s, info in enumerate(ranges):
        if s == rank or info is None or not len(own):
            continue
        if cover is not None:
            boxes, rs = info
        else:
            kmin, kmax, rs = info
            boxes = key_range_boxes(kmin, kmax, bounds, own.dim)
        lo = boxes[:, :own.dim].min(axis=0) - rs
        hi = boxes[:, own.dim:].max(axis=0) + rs
        cand = np.flatnonzero(np.all((own.points >= lo) & (own.points <= hi), axis=1))
        if len(cand) == 0:
            continue
        near = cand[_box_distance(own.points[cand], boxes) <= rs]
        rows_list.append(near)
        dest_list.append(np.full(len(near), s, dtype=np.int64))
    if rows_list:
        sel = np.concatenate(rows_list)
        dest = np.concatenate(dest_list)
    else:
        sel = np.zeros(0, dtype=np.int64)
        dest = np.zeros(0, dtype=np.int64)
    # own comes from partition, so every rank has the same optional arrays
    d, tagged, flagged = own.dim, own.tags is not None, own.dirichlet is not None
    sub = own.take(sel)
    halo = _alltoallv(comm, _pack(sub, petsc_index[sel], tagged, flagged), dest, size)
    both = np.vstack([_pack(own, petsc_index, tagged, flagged), halo])
    hp = _unpack(both, own, d, tagged, flagged, own.comm)
    pidx = np.concatenate([petsc_index, halo[:, d + 2].astype(np.int64)])
    return LocalParticles(hp, len(own), pidx, own_range, float(radius))


