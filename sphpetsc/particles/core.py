"""Particles under their first address: this module re-exports the names that now live in
:mod:`.container` (``Particles``), :mod:`.layouts` (``generate``, ``LAYOUTS``, …),
:mod:`.arrays` (``from_arrays``), :mod:`.validation` and :mod:`.tagging`, so that callers
written against it keep working. New code imports from those modules.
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
