"""How the package compiles its numba kernels: :func:`kernel`, a cached ``numba.njit``.

``cache=True`` stores the machine code under ``__pycache__`` (or ``NUMBA_CACHE_DIR``): the
compile (several seconds) is paid once per machine, not once per run. Two things are added
to numba's cache:

- a place that can be written: where neither the package's ``__pycache__`` nor numba's
  user-wide cache can (a read-only install without a home), the cache goes under the
  system's temp dir rather than failing at import (numba raises when no cache location is
  writable);
- one stamp for all kernel sources (:data:`KERNEL_SOURCES`): numba checks only the file of
  the function it loads, but a kernel holds the machine code of the kernels it calls, which
  live in other files; with the stamp, a change in any kernel source recompiles them all.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from pathlib import Path

import numba

__all__ = ["KERNEL_SOURCES", "kernel"]

_PACKAGE = Path(__file__).resolve().parent.parent
#: The modules holding compiled kernels or code they inline, or constants they freeze
#: (relative to the package); :func:`kernel` refuses a function from any other.
KERNEL_SOURCES = ("neighbours/compiled.py", "fit/compiled_fits.py", "fit/compiled_kernels.py",
                  "fit/compiled_rows.py", "fit/widening.py", "fit/constants.py",
                  "fit/carry.py", "discretisation/compiled_smoothing.py")


def _writable(path: str) -> bool:
    try:
        os.makedirs(path, exist_ok=True)
    except OSError:
        return False
    return os.access(path, os.W_OK)


def _cache_fallback() -> None:
    """Point numba at the temp dir where neither its in-tree nor its user-wide cache can
    be written (module docstring)."""
    if numba.config.CACHE_DIR:
        return
    dirs = {str((_PACKAGE / f).parent / "__pycache__") for f in KERNEL_SOURCES}
    if all(_writable(d) for d in dirs):
        return
    from numba.misc.appdirs import AppDirs

    if _writable(AppDirs(appname="numba", appauthor=False).user_cache_dir):
        return
    numba.config.CACHE_DIR = os.path.join(tempfile.gettempdir(), "sphpetsc-numba-cache")


def _sources_stamp() -> bytes:
    digest = hashlib.sha256()
    for name in KERNEL_SOURCES:
        digest.update((_PACKAGE / name).read_bytes())
    return digest.digest()


_cache_fallback()
_STAMP = _sources_stamp()


def kernel(**options):
    """``numba.njit(cache=True, **options)`` with the stamp of all kernel sources
    (module docstring).

    Examples
    --------
    >>> from sphpetsc.neighbours.compiled import k_nearest
    >>> type(k_nearest).__name__
    'CPUDispatcher'
    """
    def wrap(fun):
        path = Path(fun.__code__.co_filename).resolve()
        if path not in {_PACKAGE / name for name in KERNEL_SOURCES}:
            raise RuntimeError(f"{path}: a compiled kernel outside KERNEL_SOURCES; add its "
                               "module there (sphpetsc.neighbours.jit)")
        dispatcher = numba.njit(cache=True, **options)(fun)
        cache = getattr(dispatcher, "_cache", None)
        index = getattr(cache, "_cache_file", None)
        if index is not None and hasattr(index, "_source_stamp"):
            index._source_stamp = (index._source_stamp, _STAMP)
        return dispatcher

    return wrap
