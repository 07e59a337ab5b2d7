"""sphpetsc.neighbours.jit: every compiled kernel's cache carries the stamp of all kernel
sources (a kernel holds the machine code of the kernels it calls from other files)."""

from __future__ import annotations

import pytest

numba = pytest.importorskip("numba")


def test_every_kernel_is_stamped_with_all_sources():
    from sphpetsc.discretisation import compiled_smoothing
    from sphpetsc.fit import compiled, compiled_fits, compiled_kernels, compiled_rows
    from sphpetsc.neighbours import compiled as search
    from sphpetsc.neighbours import jit

    found = 0
    for mod in (compiled_fits, compiled_kernels, compiled_rows, search, compiled_smoothing):
        for obj in vars(mod).values():
            if isinstance(obj, numba.core.registry.CPUDispatcher) \
                    and obj.__module__ == mod.__name__:
                if getattr(obj, "_cache", None) is None or not hasattr(obj._cache, "_cache_file"):
                    continue  # inline helpers are not cached: their callers are
                assert obj._cache._cache_file._source_stamp[1] == jit._STAMP, obj
                found += 1
    assert found >= 10
    assert {k.__name__ for k in compiled.kernels()} == {
        "lsq_kernel", "particle_kernel", "particle_rows_kernel", "rows_kernel", "sums_kernel"}


def test_a_kernel_outside_the_listed_sources_is_refused():
    from sphpetsc.neighbours.jit import kernel

    def f(x):
        return x

    with pytest.raises(RuntimeError, match="outside KERNEL_SOURCES"):
        kernel()(f)
