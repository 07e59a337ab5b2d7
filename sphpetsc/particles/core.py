"""Particles under their first address: this module re-exports the names that now live in
:mod:`sphpetsc.particles.container` (``Particles``), :mod:`sphpetsc.particles.layouts`
(``generate``, ``LAYOUTS``, …), :mod:`sphpetsc.particles.arrays` (``from_arrays``),
:mod:`sphpetsc.particles.validation` and :mod:`sphpetsc.particles.tagging`. Every caller in
the package imports from those modules; this one stays only until the last callers written
against it (the partition and smoothing work in progress) move, and then goes.
"""

from sphpetsc.particles.arrays import from_arrays
from sphpetsc.particles.container import Particles
from sphpetsc.particles.layouts import (
    GRADED_GAP,
    LAYOUTS,
    MIN_GAP,
    block_range,
    boundary_share,
    generate,
    grid_shape,
)
from sphpetsc.particles.tagging import can_tag
from sphpetsc.particles.validation import find_duplicates, validate

__all__ = ["GRADED_GAP", "LAYOUTS", "MIN_GAP", "Particles", "block_range", "boundary_share",
           "can_tag", "find_duplicates", "from_arrays", "generate", "grid_shape", "validate"]
