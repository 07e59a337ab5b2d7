"""This process's memory: the one probe every report uses (Linux ``/proc``, else rusage)."""

from __future__ import annotations

import functools
import math
import resource

import numpy as np

from sphpetsc.discretisation.baselines import BASELINES, Baseline
from sphpetsc.discretisation.schemes import NONZEROS_PER_ROW_3D, PRESETS

__all__ = [
    "InsufficientMemoryError",
    "allow_returning_memory",
    "available_mb",
    "check_fits",
    "check_index_range",
    "current_rss_mb",
    "direct_solve_mb",
    "estimate_peak_mb",
    "peak_rss_mb",
    "release_free_memory",
    "reset_peak_rss",
]


def _status_mb(field: str) -> float | None:
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith(field + ":"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return None


def peak_rss_mb() -> float:
    """Peak resident set size of this process in MiB (since start, or since the last
    :func:`reset_peak_rss`)."""
    v = _status_mb("VmHWM")
    if v is None:  # no /proc: ru_maxrss is in KiB on Linux
        v = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    return v


def current_rss_mb() -> float:
    """Resident set size now, in MiB (0 where ``/proc`` is missing)."""
    v = _status_mb("VmRSS")
    return 0.0 if v is None else v


def reset_peak_rss() -> bool:
    """Reset the high-water mark to the current RSS (Linux ≥ 4.0); False if not possible."""
    try:
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")
    except OSError:
        return False
    return True


#: glibc's ``mallopt`` parameter M_MMAP_MAX and its default: how many allocations at once
#: may be served by ``mmap`` (large blocks that go back to the system when freed).
_M_MMAP_MAX = -4
_MMAP_MAX_DEFAULT = 65536


@functools.cache
def _libc():
    """glibc through ctypes (None off glibc); looked up once (``find_library`` runs
    ``ldconfig``), as every destroyed system and every hand-over to hypre asks for it."""
    import ctypes
    import ctypes.util

    name = ctypes.util.find_library("c")
    if name is None:
        return None
    try:
        libc = ctypes.CDLL(name)
        libc.mallopt  # noqa: B018 - glibc's, or AttributeError
    except (OSError, AttributeError):
        return None
    return libc


def release_free_memory() -> bool:
    """Give the heap's free pages back to the system (glibc's ``malloc_trim(0)``); True if
    called (False off glibc).

    Blocks below glibc's mmap threshold (which grows to 32 MiB as large blocks are freed)
    come from the heap, and a heap's free pages between live blocks stay resident: hypre's
    per-row arrays and a solve's smaller arrays leave hundreds of MB so after they are
    freed (measured: 184 MB free of a 197 MB heap after a 10^6-row solve, resident until
    this call). Costs about 10 ms per GB of free heap.
    """
    libc = _libc()
    if libc is None or not hasattr(libc, "malloc_trim"):
        return False
    libc.malloc_trim(0)
    return True


def allow_returning_memory() -> bool:
    """Let glibc serve large allocations by ``mmap`` again, so that a freed array goes back
    to the system; True if it was set (False off glibc).

    Loading PETSc here (Debian's 3.18 with its MPI and external packages) leaves
    M_MMAP_MAX at 0: every block is then cut from the heap, which does not shrink, so a
    rank's resident set only grows and its peak is the sum of everything it ever held
    rather than its largest live set (measured: a freed 460 MB array stayed resident; with
    this call it is returned). Called once when the package first loads PETSc
    (:mod:`sphpetsc.petsc.solver`).
    """
    libc = _libc()
    if libc is None:
        return False
    return bool(libc.mallopt(_M_MMAP_MAX, _MMAP_MAX_DEFAULT))


# --------------------------------------------------------------------------------------------
# scale guards: estimate the peak before allocating, refuse what cannot fit or overflow

#: Fitted model of the peak resident memory of one rank (see ``benchmarks/memory_estimate.py``
#: and ``docs/results/memory/memory.md``): a fixed part (interpreter, numpy/scipy/numba,
#: PETSc, MPI), a part
#: per own interior particle (points, ids, h, f, u, the neighbour search), and a part per
#: stored nonzero (our CSR rows while PETSc copies them, the AIJ matrix, hypre's copy and its
#: coarse levels).
BASE_MB = 129.0
BYTES_PER_PARTICLE = 487.0
BYTES_PER_NONZERO = 29.1

#: The 3D model (``dim=3``), fitted to the 2-rank unit-cube runs of ``lsq4p`` in
#: tests/data/memory.json (``runs_3d``: 30,000, 10^5 and 10^6 particles, 537, 552 and
#: 2,689 MiB, the model −11 %, +14 %, −6 %): the fixed part is the stencil's chunk of
#: quintic fits (512 centres × 85 neighbours × 56 monomials) and the gradient fits' chunk
#: after the solve (1,024 centres), which up to 10^5 particles outweigh what grows; a
#: particle carries its 3D halo share (0.4–0.8 of the own particles on 2 ranks).
BASE_MB_3D = 410.0
BYTES_PER_PARTICLE_3D = 2000.0

#: Nonzeros per matrix row of every discretisation the library runs, by name: each
#: method's own number (:attr:`~sphpetsc.discretisation.schemes.Scheme.nonzeros_per_row`,
#: :attr:`~sphpetsc.discretisation.baselines.Baseline.nonzeros_per_row`), gathered here
#: for :func:`estimate_peak_mb` and the memory page.
NNZ_PER_ROW: dict[str, float] = {
    **{name: s.nonzeros_per_row for name, s in PRESETS.items()},
    **{name: Baseline(name).nonzeros_per_row for name in BASELINES},
}


def estimate_peak_mb(n_interior: int, ranks: int = 1, nnz_per_row: float | None = None,
                     n_boundary: int | None = None, scheme: str = "lsq", dim: int = 2
                     ) -> float:
    """Estimated peak resident memory of one rank of a solve, in MiB.

    Parameters
    ----------
    n_interior : int
        Global number of interior particles (unknowns).
    ranks : int
        MPI ranks sharing the particles evenly.
    nnz_per_row : float, optional
        Nonzeros per row of −Δ_h (the scheme's stencil size); default the value of
        ``scheme`` in :data:`NNZ_PER_ROW`.
    n_boundary : int, optional
        Global number of boundary particles; default 4·sqrt(n_interior) (the unit square),
        6·n_interior^(2/3) in 3D (the unit cube).
    scheme : str
        Preset or baseline (any name of :data:`NNZ_PER_ROW`, e.g. ``"lsq6"`` or ``"fd5"``)
        whose stencil size is used when ``nnz_per_row`` is not given (in 3D a name of
        :data:`~sphpetsc.discretisation.schemes.NONZEROS_PER_ROW_3D`).
    dim : int
        2, or 3 for the 3D model (:data:`BASE_MB_3D`, :data:`BYTES_PER_PARTICLE_3D`).

    Returns
    -------
    float
        MiB per rank (the same meaning as the summary's ``peak_rss_mb``).

    Raises
    ------
    ValueError
        For a non-positive count or rank number, or a name not in :data:`NNZ_PER_ROW`.

    Examples
    --------
    >>> estimate_peak_mb(10**6, ranks=2) < estimate_peak_mb(10**6, ranks=1)
    True
    >>> round(estimate_peak_mb(10**6, ranks=2, scheme="lsq4p", dim=3))  # measured 2,689
    2531
    """
    n = _positive_int(n_interior, "n_interior")
    r = _positive_int(ranks, "ranks")
    if dim not in (2, 3):
        raise ValueError(f"dim must be 2 or 3, got {dim!r}")
    table = NNZ_PER_ROW if dim == 2 else NONZEROS_PER_ROW_3D
    if nnz_per_row is None:
        if scheme not in table:
            raise ValueError(f"scheme must be one of {sorted(table)}, got {scheme!r}")
        nnz_per_row = table[scheme]
    if not (nnz_per_row > 0 and math.isfinite(nnz_per_row)):
        raise ValueError(f"nnz_per_row must be a positive number, got {nnz_per_row!r}")
    if n_boundary is not None:
        nb = float(n_boundary)
    else:
        nb = 4.0 * math.sqrt(n) if dim == 2 else 6.0 * n ** (2.0 / 3.0)
    n_local = (n + nb) / r
    rows_local = n / r
    base, per_particle = ((BASE_MB, BYTES_PER_PARTICLE) if dim == 2
                          else (BASE_MB_3D, BYTES_PER_PARTICLE_3D))
    per_rank = per_particle * n_local + BYTES_PER_NONZERO * nnz_per_row * rows_local
    return base + per_rank / 2.0**20


#: MUMPS LU of −Δ_h, measured (INFOG(17), the total over ranks, one rank, lsq4p's rows of
#: uniform random particles, 29.6 nonzeros per row): 57 MB at 20,000 and 287 MB at 80,000
#: unknowns, so ∝ N^1.17 (nested dissection in 2D); the model doubles it for safety.
DIRECT_MB_COEFFICIENT = 2 * 5.3e-4
DIRECT_MB_EXPONENT = 1.17


def direct_solve_mb(n_unknowns: int, nnz_per_row: float, ranks: int = 1) -> float:
    """Estimated MiB per rank that a direct solve (MUMPS LU) of the system needs on top of
    what the run already holds.

    Examples
    --------
    >>> round(direct_solve_mb(20000, 29.6))
    114
    """
    n = _positive_int(n_unknowns, "n_unknowns")
    r = _positive_int(ranks, "ranks")
    total = DIRECT_MB_COEFFICIENT * n**DIRECT_MB_EXPONENT * max(float(nnz_per_row), 1.0) / 29.6
    return total / r


def available_mb(meminfo: str = "/proc/meminfo") -> float | None:
    """``MemAvailable`` of this machine in MiB (None where the kernel does not report it)."""
    try:
        with open(meminfo) as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) / 1024.0
    except (OSError, ValueError, IndexError):
        pass
    return None


class InsufficientMemoryError(MemoryError, ValueError):
    """A run that cannot fit in this machine's memory (also a ``ValueError``, so the CLI
    reports it as one line like any other bad input)."""


def check_fits(estimate_mb: float, ranks: int = 1, available: float | None = None,
               ranks_here: int | None = None, margin: float = 0.9) -> None:
    """Refuse a run whose estimated peak does not fit in the memory available here.

    Parameters
    ----------
    estimate_mb : float
        Estimated peak per rank in MiB (:func:`estimate_peak_mb`).
    ranks : int
        Ranks of the run.
    available : float, optional
        MiB available; default ``MemAvailable`` from ``/proc/meminfo`` (no check where
        that is missing).
    ranks_here : int, optional
        How many of the ranks share this machine's memory (default all of them).
    margin : float
        Fraction of the available memory a run may use (the rest is left to the system, so
        that the kernel's OOM killer never has to choose).

    Raises
    ------
    InsufficientMemoryError
        One line: the estimate per rank, what is available, and what to change.

    Examples
    --------
    >>> check_fits(100.0, ranks=2, available=1000.0)
    >>> try:
    ...     check_fits(800.0, ranks=2, available=1000.0)
    ... except InsufficientMemoryError as exc:
    ...     print(str(exc)[:51])
    needs about 0.78 GiB per rank (1.6 GiB on 2 ranks),
    """
    r = _positive_int(ranks, "ranks")
    here = r if ranks_here is None else _positive_int(ranks_here, "ranks_here")
    avail = available_mb() if available is None else float(available)
    if avail is None:
        return
    need = estimate_mb * here
    if need > margin * avail:
        gib = 1024.0
        total = f" ({need / gib:.2g} GiB on {here} ranks)" if here > 1 else ""
        raise InsufficientMemoryError(
            f"needs about {estimate_mb / gib:.2g} GiB per rank{total}, the machine has "
            f"{avail / gib:.2g} GiB available: use fewer particles or more ranks"
            + (" on more machines" if here == r else "")
        )


def check_index_range(n_global: int, nnz_local: int = 0, index_dtype=np.int32) -> None:
    """Refuse global ids or local nonzero counts that PETSc's integer type cannot hold.

    PETSc here is built with 32-bit ``PetscInt`` (``PETSc.IntType`` is int32): row and column
    numbers, and a rank's CSR row pointer, must stay ≤ 2^31 − 1, or the casts wrap around
    silently. Pass ``PETSc.IntType`` as ``index_dtype`` to follow the PETSc in use.

    Parameters
    ----------
    n_global : int
        Global number of unknowns (ids 0 … n_global − 1).
    nnz_local : int
        Nonzeros of the largest rank's block of rows.
    index_dtype : numpy dtype
        PETSc's index type.

    Raises
    ------
    ValueError
        One line naming the count, the limit and the fix.

    Examples
    --------
    >>> check_index_range(2**31 - 1)
    >>> check_index_range(2**31)  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    ValueError: 2147483648 unknowns exceed PETSc's 32-bit index range (at most 2147483647 ...
    """
    limit = int(np.iinfo(np.dtype(index_dtype)).max)
    bits = np.dtype(index_dtype).itemsize * 8
    fix = "use fewer particles, or a PETSc built with --with-64-bit-indices"
    if int(n_global) > limit:
        raise ValueError(
            f"{int(n_global)} unknowns exceed PETSc's {bits}-bit index range (at most "
            f"{limit} global ids): {fix}"
        )
    if int(nnz_local) > limit:
        raise ValueError(
            f"{int(nnz_local)} nonzeros on one rank exceed PETSc's {bits}-bit index range "
            f"(at most {limit}): use more ranks, {fix}"
        )


def _positive_int(v, what: str) -> int:
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v <= 0:
        raise ValueError(f"{what} must be a positive integer, got {v!r}")
    return int(v)
