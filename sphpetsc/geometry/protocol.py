"""What the method asks of a domain D ⊂ R^d: the :class:`Domain` protocol, boundary tags
and :func:`boundary_info` with the corner rule.

The assembly uses only this protocol (inside test, distance to ∂D, projection onto ∂D,
boundary sampling), so a new shape is a new class, not a change to the stencil code.
Boundary tags name the parts of ∂D that carry a condition (:func:`boundary_tags`); ``all``
selects every tag on every domain. The helpers at the end are what the shapes
(:mod:`.shapes`, :mod:`.polygon`) share in implementing it.
"""

from __future__ import annotations

from typing import NamedTuple, Protocol, runtime_checkable

import numpy as np

__all__ = ["ALL", "BoundaryInfo", "Domain", "block_indices", "boundary_info", "boundary_tags",
           "check_finite", "check_spacing", "check_tag_name", "unit_rows", "vertex_tolerance"]


@runtime_checkable
class Domain(Protocol):
    """What the method asks of a domain. All methods take points of shape (n, d).

    The 2D shapes have d = 2; the solids of :mod:`.solids` answer the same questions for
    d = 3 (with ``dim``, ``volume`` and ``boundary_sample``).
    """

    @property
    def bounds(self) -> tuple[float, ...]:
        """(xmin, ymin, …, xmax, ymax, …) of a box that contains D: d minima, d maxima."""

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
    # (sphpetsc.particles.layouts.boundary_share). A domain without them is sliced from
    # the whole set.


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


def unit_rows(v: np.ndarray) -> np.ndarray:
    """Rows of ``v`` (vectors along its last axis) scaled to unit length (a zero row stays
    zero)."""
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.where(n > 0, n, 1.0)


def vertex_tolerance(domain) -> float:
    """Points closer than this to a vertex are at the vertex (a relative 1e-9 of the
    domain's size, in any dimension)."""
    b = np.asarray(domain.bounds, dtype=float)
    d = len(b) // 2
    return 1e-9 * float(np.max(b[d:] - b[:d]))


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
                        unit_rows(-grad))


def check_tag_name(name) -> str:
    """A boundary tag name: a non-empty string without ':' (the CLI's separator)."""
    if not isinstance(name, str) or not name.strip() or ":" in name:
        raise ValueError(f"a boundary tag name must be a non-empty string without ':', got "
                         f"{name!r}")
    name = name.strip()
    if name == ALL:
        raise ValueError(f"the boundary tag name {ALL!r} is reserved (it selects every tag)")
    return name


def block_indices(total: int, start: int, stop: int | None) -> np.ndarray:
    """The point indices [start, stop) of a boundary of ``total`` points (stop None: the
    end)."""
    stop = total if stop is None else stop
    if not 0 <= start <= stop <= total:
        raise ValueError(f"boundary block [{start}, {stop}) is not within [0, {total})")
    return np.arange(start, stop, dtype=np.int64)


def check_spacing(spacing: float) -> float:
    """``spacing`` as a float, if it is a positive finite boundary spacing."""
    if not (spacing > 0 and np.isfinite(spacing)):
        raise ValueError(f"boundary spacing must be positive, got {spacing!r}")
    return float(spacing)


def check_finite(name: str, **vals: float) -> None:
    """One line naming the parameters of the shape ``name`` that are not finite numbers."""
    bad = {k: v for k, v in vals.items()
           if not (isinstance(v, (int, float, np.integer, np.floating)) and np.isfinite(v))}
    if bad:
        raise ValueError(f"{name} needs finite numbers, got {bad}")
