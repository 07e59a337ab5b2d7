"""Particle layouts in a 3D domain: grid, jitter and Halton, exactly the requested count.

The count is the number of *interior* particles; the boundary particles come from the
domain's analytic sampling at about the interior spacing dx = (|D|/N)^{1/3}. Ids: interior
0 … N−1 in generation order, boundary N … N + N_b − 1 in the domain's boundary order (so a
boundary particle's normal and tag are ``domain.boundary_sample(dx)`` at index id − N).

Every layout is a function of the global index alone, so a part ``(rank, size)`` is made
without the others and the union over the parts is the same set, bit for bit, on any
rank count:

``halton``
    A scrambled 3D Halton sequence (seeded) in the bounding box, the points strictly inside
    D kept in sequence order; a part starts the engine at the first candidate it needs
    (counting the candidates before it in blocks), not at zero.
``grid``
    A cell-centred cubic lattice over the bounding box with its step s tuned until at least
    N and at most N plus about half a layer along ∂D lie strictly inside; the surplus
    nearest to ∂D is dropped (stable: ties keep lattice order). In the unit cube with
    N = n³ it is the n × n × n lattice of step 1/n.
``jitter``
    The same lattice, each node moved by a uniform offset of at most s/4 per coordinate,
    drawn per block of 2¹⁶ lattice indices from ``default_rng([seed, block])``.

Every rank builds the lattice whole (O(N) memory, as the 2D layouts do) and keeps its block.
"""

from __future__ import annotations

import numpy as np

from sphpetsc.particles.container import Particles

__all__ = ["LAYOUTS", "boundary_share", "generate", "spacing_of"]

LAYOUTS = ("grid", "jitter", "halton")
_JITTER = 0.25
_BLOCK = 1 << 16


def spacing_of(domain, n: int) -> float:
    """The mean interior spacing dx = (|D|/n)^{1/3}."""
    return float((domain.volume / n) ** (1.0 / 3.0))


def _split(total: int, part: tuple[int, int]) -> tuple[int, int]:
    rank, size = part
    return total * rank // size, total * (rank + 1) // size


def _halton(seed: int):
    from sphpetsc.particles.halton import ScrambledHalton

    return ScrambledHalton(3, np.random.default_rng(seed))


def _halton_block(seed: int, start: int, count: int) -> np.ndarray:
    """Points start … start + count − 1 of the seeded sequence (unit cube)."""
    eng = _halton(seed)
    if isinstance(getattr(eng, "num_generated", None), int):
        eng.num_generated = start  # the van der Corput digits need only the index
    else:  # pragma: no cover - another scipy's engine
        eng.fast_forward(start)
    return eng.random(count)


_CAND = 1 << 15  # Halton candidates per block: a part counts the inside ones block by block


def _halton_in(domain, a: int, b: int, seed: int) -> np.ndarray:
    lo, hi = np.array(domain.bounds[:3]), np.array(domain.bounds[3:])
    mine, seen, start = [], 0, 0
    while seen < b:
        cand = lo + _halton_block(seed, start, _CAND) * (hi - lo)
        cand = cand[domain.distance(cand) > 0.0]
        x, y = max(a - seen, 0), min(b - seen, len(cand))
        if y > x:
            mine.append(cand[x:y])
        seen += len(cand)
        start += _CAND
    return np.vstack(mine) if mine else np.empty((0, 3))


def _jitter(seed: int, a: int, b: int) -> np.ndarray:
    out = np.empty((b - a, 3))
    if b <= a:
        return out
    for blk in range(a // _BLOCK, (b - 1) // _BLOCK + 1):
        vals = np.random.default_rng([seed, blk]).uniform(-_JITTER, _JITTER, (_BLOCK, 3))
        x, y = max(a, blk * _BLOCK), min(b, (blk + 1) * _BLOCK)
        out[x - a:y - a] = vals[x - blk * _BLOCK:y - blk * _BLOCK]
    return out


def _lattice_in(domain, n: int, layout: str, seed: int) -> tuple[np.ndarray, float]:
    """Exactly n (jittered) lattice points strictly inside D, and the lattice step."""
    lo, hi = np.array(domain.bounds[:3]), np.array(domain.bounds[3:])
    s = spacing_of(domain, n)
    area = float(getattr(domain, "surface_area", 6.0 * domain.volume ** (2.0 / 3.0)))
    for _ in range(80):
        m = np.ceil((hi - lo) / s - 1e-9).astype(np.int64)
        k = np.arange(int(np.prod(m)), dtype=np.int64)
        ijk = np.column_stack([k % m[0], (k // m[0]) % m[1], k // (m[0] * m[1])])
        p = lo + (ijk + 0.5) * s
        if layout == "jitter":
            p = p + _jitter(seed, 0, len(p)) * s
        d = domain.distance(p)
        keep = d > 0.0
        p, d = p[keep], d[keep]
        c = len(p)
        # a surplus of at most about half a layer along ∂D is trimmed below
        if n <= c <= n + max(8.0, 0.5 * area / s**2):
            break
        s *= (c / n) ** (1.0 / 3.0) if c > n else min((c / n) ** (1.0 / 3.0), 0.999) if c else 0.5
    else:
        raise RuntimeError(f"could not fit a lattice of {n} points into {domain!r}")
    if c > n:
        drop = np.argsort(d, kind="stable")[: c - n]
        mask = np.ones(c, dtype=bool)
        mask[drop] = False
        p = p[mask]
    return p, float(s)


def boundary_share(domain, spacing: float, part: tuple[int, int] = (0, 1)
                   ) -> tuple[np.ndarray, int, int]:
    """(points, total, first): the ``part``-th contiguous block of the boundary points."""
    nb = int(domain.boundary_count(spacing))
    a, b = _split(nb, part)
    return np.asarray(domain.boundary_block(spacing, a, b), dtype=float), nb, a


def generate(domain, n: int, layout: str = "halton", seed: int = 0,
             part: tuple[int, int] = (0, 1)) -> Particles:
    """Interior and boundary particles in a 3D ``domain`` (a solid or a surface mesh).

    Parameters
    ----------
    domain
        A 3D domain (``dim == 3``: :mod:`sphpetsc.geometry.solids`, a ``SurfaceMesh``).
    n : int
        Interior particles, exactly.
    layout : {'halton', 'grid', 'jitter'}
    seed : int
    part : (rank, size)
        Which contiguous block of the interior and of the boundary particles to make.

    Returns
    -------
    Particles
        ``points`` (m, 3); ``spacing`` dx = (|D|/n)^{1/3} for Halton, the lattice step for
        grid and jitter (the boundary particles use it too).

    Examples
    --------
    >>> from sphpetsc.geometry.solids import Box
    >>> p = generate(Box(), 1000, "grid")
    >>> p.n_interior, round(p.spacing, 12), p.n_boundary
    (1000, 0.1, 602)
    """
    if getattr(domain, "dim", None) != 3:
        raise ValueError(f"generate: a 3D domain is needed (dim == 3), got "
                         f"{type(domain).__name__}")
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n <= 0:
        raise ValueError(f"particles (interior count) must be a positive integer, got {n!r}")
    if layout not in LAYOUTS:
        raise ValueError(f"layout must be one of {list(LAYOUTS)}, got {layout!r}")
    rank, size = part
    if not 0 <= rank < size:
        raise ValueError(f"part must be (rank, size) with 0 ≤ rank < size, got {part!r}")
    a, b = _split(int(n), part)
    if layout == "halton":
        spacing = spacing_of(domain, int(n))
        pts = _halton_in(domain, a, b, seed)
    else:
        lattice, spacing = _lattice_in(domain, int(n), layout, seed)
        pts = lattice[a:b]
    block, nb, ba = boundary_share(domain, spacing, part)
    points = np.vstack([pts, block])
    boundary = np.zeros(len(points), dtype=bool)
    boundary[len(pts):] = True
    ids = np.concatenate([np.arange(a, b), n + ba + np.arange(len(block))]).astype(np.int64)
    return Particles(points, boundary, ids, spacing, int(n), nb, layout, domain)
