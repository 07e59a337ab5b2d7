"""ParaView output and the files around it, in one import: VTU / PVTU of scattered points
(:mod:`sphpetsc.io.vtu`), output names and the writable check (:mod:`sphpetsc.io.paths`),
atomic files, JSON and figures (:mod:`sphpetsc.io.files`).

Files never appear half-written: everything goes to hidden temporary files first and is
renamed into place only once every rank has succeeded.
"""

from __future__ import annotations

from sphpetsc.io.files import PathLike, atomic_write, save_figure, write_json
from sphpetsc.io.paths import (
    DEFAULT_STEM,
    OutputNotWritableError,
    check_writable,
    resolve_output,
)
from sphpetsc.io.vtu import particle_point_data, read_solution, write_solution

__all__ = [
    "DEFAULT_STEM",
    "OutputNotWritableError",
    "PathLike",
    "atomic_write",
    "check_writable",
    "particle_point_data",
    "read_solution",
    "resolve_output",
    "save_figure",
    "write_json",
    "write_solution",
]
