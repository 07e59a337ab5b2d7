"""The :class:`Particles` container: points (n, d), the boundary mask, global ids, boundary
tags and normals, user Dirichlet flags, and the communicator that shares them.

Global particle ids: interior particles 0 … N−1, boundary particles N … N+N_b−1; a rank
holds any subset of them (:meth:`Particles.take`). Every boundary particle carries the tag
of its part of ∂D and its outward unit normal
(:func:`sphpetsc.geometry.protocol.boundary_info`, which states the corner rule).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from sphpetsc.geometry.protocol import ALL
from sphpetsc.particles.tagging import tag_arrays

__all__ = ["PER_PARTICLE", "Particles"]


@dataclass(frozen=True)
class Particles:
    """A set of particles (all of them, or one rank's share).

    Attributes
    ----------
    points : ndarray, shape (n, d)
        Coordinates, d = 2 or 3 (the domain's dimension).
    boundary : ndarray of bool, shape (n,)
        True for particles on ∂D (known values g).
    ids : ndarray of int64, shape (n,)
        Global particle ids, stable whatever the number of ranks.
    spacing : float
        Mean interior particle spacing dx; the scheme's h is κ·dx.
    n_interior, n_boundary : int
        Global counts.
    layout : str
        How they were made (``grid``, ``jitter``, ``halton`` or ``user``).
    domain : Domain or None
        The domain D they fill (set by :func:`~sphpetsc.particles.layouts.generate` and
        :func:`~sphpetsc.particles.arrays.from_arrays`).
    comm : mpi4py communicator or None
        The ranks that share the set (``None``: held whole by one process). Like the mesh
        of DOLFINx, the particles carry it, so no later call takes it again.
    tags : ndarray of int16, shape (n,), or None
        The boundary tag of each boundary particle, an index into ``tag_names``; −1 at
        interior particles. ``None`` only for a set built by hand (see :meth:`with_tags`).
    corner_tags : ndarray of int16, shape (n,), or None
        At a corner between two differently tagged sides, the other side's tag; else −1
        (the corner rule: :func:`sphpetsc.geometry.protocol.boundary_info`).
    normals : ndarray, shape (n, d), or None
        Outward unit normals of boundary particles; zero rows at interior particles.
    tag_names : tuple of str
        The domain's tag names (:func:`sphpetsc.geometry.protocol.boundary_tags`).
    dirichlet : ndarray of bool, shape (n,), or None
        Particles a user flagged Dirichlet (a free surface), interior or boundary ones;
        ``None``: none flagged.
    dirichlet_values : ndarray, shape (n,), or None
        Their values; NaN where not flagged, or where the problem's g is to be used.
    """

    points: np.ndarray
    boundary: np.ndarray
    ids: np.ndarray
    spacing: float
    n_interior: int
    n_boundary: int
    layout: str = "user"
    domain: Any = field(default=None, repr=False, compare=False)
    comm: Any = field(default=None, repr=False, compare=False)
    tags: np.ndarray | None = field(default=None, repr=False, compare=False)
    corner_tags: np.ndarray | None = field(default=None, repr=False, compare=False)
    normals: np.ndarray | None = field(default=None, repr=False, compare=False)
    tag_names: tuple[str, ...] = field(default=(), compare=False)
    dirichlet: np.ndarray | None = field(default=None, repr=False, compare=False)
    dirichlet_values: np.ndarray | None = field(default=None, repr=False, compare=False)

    def __len__(self) -> int:
        return len(self.ids)

    @property
    def dim(self) -> int:
        """The dimension d of the points."""
        return int(self.points.shape[1]) if self.points.ndim == 2 else 2

    @property
    def interior(self) -> np.ndarray:
        """Points of the interior particles held here."""
        return self.points[~self.boundary]

    @property
    def boundary_tag_ids(self) -> np.ndarray:
        """Tag ids of the boundary particles held here, in their order (int16, (m,))."""
        return self._tagged().tags[self.boundary]

    @property
    def boundary_normals(self) -> np.ndarray:
        """Outward unit normals of the boundary particles held here ((m, d))."""
        return self._tagged().normals[self.boundary]

    def _tagged(self) -> Particles:
        if self.tags is None:
            raise ValueError("these particles carry no boundary tags (built by hand); call "
                             "with_tags() first")
        return self

    def tag_id(self, name: str) -> int:
        """The id of tag ``name`` (one line naming the domain's tags if it has none)."""
        if name in self.tag_names:
            return self.tag_names.index(name)
        raise ValueError(f"unknown boundary tag {name!r}; this domain's tags are "
                         f"{', '.join(('all', *self.tag_names))}")

    def tag_mask(self, name: str) -> np.ndarray:
        """True at the boundary particles held here whose tag is ``name`` (``all``: every
        boundary particle)."""
        if name == ALL:
            return self.boundary.copy()
        return self.boundary & (self._tagged().tags == self.tag_id(name))

    def with_tags(self) -> Particles:
        """These particles with tags and normals from their domain (itself if they have
        them)."""
        if self.tags is not None:
            return self
        if self.domain is None:
            raise ValueError("particles without a domain cannot be tagged")
        tags, corner, normals, names = tag_arrays(self.domain, self.points, self.boundary,
                                                   self.spacing)
        return replace(self, tags=tags, corner_tags=corner, normals=normals, tag_names=names)

    def take(self, index: np.ndarray) -> Particles:
        """The subset ``index`` (a mask or indices), with the same global metadata."""
        opt = {name: None if getattr(self, name) is None else getattr(self, name)[index]
               for name in PER_PARTICLE}
        return replace(
            self, points=self.points[index], boundary=self.boundary[index], ids=self.ids[index],
            **opt)


#: The optional per-particle arrays of :class:`Particles` (carried by take and partition).
PER_PARTICLE = ("tags", "corner_tags", "normals", "dirichlet", "dirichlet_values")
