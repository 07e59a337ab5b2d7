"""Particles from a user's own arrays (:func:`from_arrays`): the whole set or one rank's
share, with given or derived boundary particles, tags and normals, and Dirichlet flags."""

from __future__ import annotations

from typing import Any

import numpy as np

from sphpetsc.geometry.protocol import Domain, boundary_tags
from sphpetsc.particles.container import Particles
from sphpetsc.particles.layouts import boundary_share
from sphpetsc.particles.tagging import tag_arrays
from sphpetsc.particles.validation import check_domain, mean_spacing, validate

__all__ = ["from_arrays"]


def _as_points(arr, name: str, d: int = 2) -> np.ndarray:
    try:
        pts = np.asarray(arr, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} particles must be an array of shape (n, {d}) of numbers"
                         ) from None
    if pts.ndim != 2 or pts.shape[1] != d:
        if pts.size == 0:
            return np.empty((0, d))
        raise ValueError(f"{name} particles must be an array of shape (n, {d}), got shape "
                         f"{pts.shape}")
    return pts


def from_arrays(
    domain: Domain,
    interior: np.ndarray,
    boundary: np.ndarray | None = None,
    spacing: float | None = None,
    id_offset: tuple[int, int] = (0, 0),
    totals: tuple[int, int] | None = None,
    comm: Any = None,
    *,
    tags: np.ndarray | None = None,
    normals: np.ndarray | None = None,
    dirichlet: np.ndarray | None = None,
    values: Any = None,
) -> Particles:
    """Particles from a user's own arrays (the whole set, or this rank's share).

    Parameters
    ----------
    domain : Domain
    interior : array_like, shape (n, d)
        Interior particles, strictly inside ``domain``. A share may be empty (e.g. rank 0
        passes everything and the other ranks empty arrays).
    boundary : array_like, shape (m, d), optional
        Particles on ∂D. If omitted (on every rank), boundary particles are placed along
        ∂D at about the mean interior spacing; with ``comm`` each rank keeps its block.
    spacing : float, optional
        The mean spacing dx (h = κ·dx); default sqrt(|D| / N), N the global count.
    id_offset, totals
        Without ``comm``, for a share of a distributed set: the first global interior and
        boundary id of this share, and the global counts (the defaults describe a set
        held whole). With ``comm`` they are computed (ignored if given).
    comm : mpi4py communicator, optional
        The ranks sharing the set. Collective: every rank must call; if one rank's data is
        bad, every rank raises (the others a :class:`~sphpetsc.collective.RankError`).
    tags : array_like, shape (m,), optional
        The boundary particles' tags, as names or as ids into the domain's
        :func:`~sphpetsc.geometry.protocol.boundary_tags` (needs ``boundary``). Default: from the
        domain (:func:`~sphpetsc.geometry.protocol.boundary_info`, with its corner rule); given tags
        have no corner tags.
    normals : array_like, shape (m, d), optional
        The boundary particles' outward unit normals (needs ``boundary``). Default: the
        domain's.
    dirichlet : array_like of bool, optional
        Particles flagged Dirichlet whatever the boundary conditions say (the free surface
        of ISPH, p = 0, which no geometry describes): a mask over ``interior`` (length n),
        or over ``interior`` then ``boundary`` (length n + m).
    values : float or array_like, optional
        Their values: one number, an array like ``dirichlet`` or one value per flagged
        particle; NaN, or the default None, means the problem's g at that particle.

    Raises
    ------
    ValueError
        For non-finite coordinates, interior particles outside or on ∂D, boundary particles
        off ∂D, duplicate particles (within a rank's share), no interior particle, or bad
        tags, normals, dirichlet flags or values.
    """
    from sphpetsc.collective import collective_errors

    with collective_errors(comm, "from_arrays"):
        check_domain(domain)
        d = int(getattr(domain, "dim", 2))  # the domain's dimension
        placed = boundary is None  # boundary particles placed here, along ∂D
        interior = _as_points(interior, "interior", d)
        if boundary is not None:
            boundary = _as_points(boundary, "boundary", d)
        elif tags is not None or normals is not None:
            raise ValueError("tags= and normals= describe given boundary particles; pass "
                             "boundary= too")
        if comm is None and totals is None and len(interior) == 0:
            raise ValueError(
                f"interior particles must be a non-empty array of shape (n, {d}), got shape "
                f"{interior.shape}"
            )
    if comm is not None:
        counts = comm.allgather((len(interior), None if boundary is None else len(boundary)))
        rank = comm.Get_rank()
        n_tot = sum(c[0] for c in counts)
        place = all(c[1] is None for c in counts)
        nb_counts = [c[1] or 0 for c in counts]
        id_offset = (sum(c[0] for c in counts[:rank]), sum(nb_counts[:rank]))
        totals = (n_tot, None if place else sum(nb_counts))
    with collective_errors(comm, "from_arrays"):
        n_tot = totals[0] if totals else len(interior)
        if n_tot < 1:
            raise ValueError("interior particles: every rank's share is empty; at least one "
                             "interior particle is needed")
        if spacing is None:
            spacing = mean_spacing(domain, n_tot)
        if not (isinstance(spacing, (int, float, np.floating, np.integer)) and spacing > 0
                and np.isfinite(spacing)):
            raise ValueError(f"spacing must be a positive number, got {spacing!r}")
        if comm is not None and totals[1] is None:  # placed along ∂D, each rank its block
            boundary, nb, ba = boundary_share(domain, spacing,
                                              (comm.Get_rank(), comm.Get_size()))
            id_offset = (id_offset[0], ba)
            totals = (n_tot, nb)
        elif boundary is None:
            boundary = domain.boundary_points(spacing)
        boundary = boundary.reshape(-1, interior.shape[1])
        validate(domain, interior, boundary, spacing)
        nb_tot = totals[1] if totals else len(boundary)
        points = np.vstack([interior, boundary])
        mask = np.zeros(len(points), dtype=bool)
        mask[len(interior):] = True
        names = boundary_tags(domain)
        if placed and tags is None and normals is None:
            # the domain's own boundary points: its sample can tag them, if it has one
            tag_arr, corner, normal_arr, names = tag_arrays(domain, points, mask, spacing)
        elif callable(getattr(domain, "boundary_info", None)) or len(names) == 1:
            tag_arr, corner, normal_arr, names = tag_arrays(domain, points, mask)
        elif tags is not None and normals is not None:
            n_all = len(points)
            tag_arr = np.full(n_all, -1, dtype=np.int16)
            corner = np.full(n_all, -1, dtype=np.int16)
            normal_arr = np.zeros(points.shape)
        elif tags is not None or normals is not None:
            raise ValueError(f"a {type(domain).__name__} cannot tag given boundary points "
                             "(it has no boundary_info): pass both tags= and normals=")
        else:  # its own sample can tag only its own points: these carry no tags
            tag_arr = corner = normal_arr = None
            names = ()
        if tags is not None:
            tag_arr[mask] = _user_tags(tags, names, len(boundary))
            corner[mask] = -1
        if normals is not None:
            normal_arr[mask] = _user_normals(normals, len(boundary), points.shape[1])
        flags, vals = _user_dirichlet(dirichlet, values, len(interior), len(boundary))
    ids = np.concatenate(
        [id_offset[0] + np.arange(len(interior)), n_tot + id_offset[1] + np.arange(len(boundary))]
    ).astype(np.int64)
    return Particles(points, mask, ids, float(spacing), n_tot, nb_tot, "user", domain, comm,
                     tags=tag_arr, corner_tags=corner, normals=normal_arr, tag_names=names,
                     dirichlet=flags, dirichlet_values=vals)


def _user_tags(tags, names: tuple[str, ...], m: int) -> np.ndarray:
    """Tag ids (int16, (m,)) from names or ids, each checked against ``names``."""
    arr = np.asarray(tags)
    if arr.shape != (m,):
        raise ValueError(f"tags must have one entry per boundary particle, shape ({m},), got "
                         f"shape {arr.shape}")
    known = ", ".join(("all", *names))
    if arr.dtype.kind in "US" or arr.dtype == object:
        lookup = {n: i for i, n in enumerate(names)}
        bad = [t for t in arr.tolist() if t not in lookup]
        if bad:
            raise ValueError(f"unknown boundary tag {bad[0]!r} in tags; this domain's tags are "
                             f"{known}")
        return np.array([lookup[t] for t in arr.tolist()], dtype=np.int16)
    if arr.dtype.kind not in "iu" and not (arr.dtype.kind == "f" and np.all(arr == np.round(arr))):
        raise ValueError(f"tags must be tag names or integer ids, got dtype {arr.dtype}")
    bad = (arr < 0) | (arr >= len(names))
    if np.any(bad):
        raise ValueError(f"tag id {arr[bad][0]!r} is out of range: this domain has "
                         f"{len(names)} tag(s) ({known})")
    return arr.astype(np.int16)


def _user_normals(normals, m: int, d: int) -> np.ndarray:
    """Given outward normals, checked to be (m, d), finite and of unit length."""
    try:
        arr = np.asarray(normals, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"normals must be an array of shape ({m}, {d}) of numbers") from None
    if arr.shape != (m, d):
        raise ValueError(f"normals must have shape ({m}, {d}) (one per boundary particle), "
                         f"got shape {arr.shape}")
    length = np.linalg.norm(arr, axis=1) if m else np.ones(0)
    bad = ~np.isfinite(length) | (np.abs(length - 1.0) > 1e-6)
    if np.any(bad):
        k = int(np.flatnonzero(bad)[0])
        raise ValueError(f"normals must be unit vectors: normal {k} has length {length[k]:.6g}")
    return arr


def _user_dirichlet(dirichlet, values, n: int, m: int):
    """The Dirichlet flags (bool, (n + m,)) and values (NaN where not given), or Nones."""
    if dirichlet is None:
        if values is not None:
            raise ValueError("values= are the values of particles flagged dirichlet=; pass "
                             "the mask too")
        return None, None
    flags = np.asarray(dirichlet)
    if flags.ndim != 1 or len(flags) not in (n, n + m):
        lengths = f"{n} (interior)" + (f" or {n + m} (interior, then boundary)" if m else "")
        raise ValueError(f"dirichlet must be a mask of length {lengths}, got shape "
                         f"{flags.shape}")
    if flags.dtype != bool:
        if not np.all((flags == 0) | (flags == 1)):
            raise ValueError("dirichlet must be a mask of booleans (or 0/1)")
        flags = flags.astype(bool)
    full = np.zeros(n + m, dtype=bool)
    full[:len(flags)] = flags
    vals = np.full(n + m, np.nan)
    if values is not None:
        v = np.asarray(values, dtype=float)
        if v.ndim == 0:
            vals[full] = float(v)
        elif v.shape == (len(flags),):
            vals[:len(flags)] = np.where(flags, v, np.nan)
        elif v.shape == (int(flags.sum()),):
            vals[full] = v
        else:
            raise ValueError(f"values must be one number, {len(flags)} values (like "
                             f"dirichlet) or {int(flags.sum())} (one per flagged particle), "
                             f"got shape {v.shape}")
        if np.any(np.isinf(vals)):
            raise ValueError("values of the particles flagged dirichlet must be finite (NaN: "
                             "the problem's g there)")
    return full, vals
