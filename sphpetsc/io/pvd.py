"""ParaView time series: a ``.pvd`` collection that lists one file per time, so ParaView
opens the files as one data set with a time axis (the VCR controls step through it).

The collection names each file relative to its own folder, so the folder can be moved.
Rank 0 writes it atomically (:func:`~sphpetsc.io.files.atomic_write`); every rank learns
whether it succeeded.
"""

from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from sphpetsc.collective import SELF, agree
from sphpetsc.io.files import PathLike, atomic_write

__all__ = ["read_collection", "write_collection"]


def write_collection(path: PathLike, entries: Sequence[tuple[float, PathLike]],
                     comm: Any = None) -> Path:
    """Write a ``.pvd`` collection of ``(time, file)`` entries (collective over ``comm``).

    Parameters
    ----------
    path : str or os.PathLike
        The collection's name; it must end in ``.pvd`` and its folder must exist.
    entries : sequence of (float, path)
        Each time and the file (``.vtu``/``.pvtu``) that holds it (absolute, or relative
        to the working directory, as :func:`~sphpetsc.io.vtu.write_solution` returns it),
        in increasing time; the collection names it relative to its own folder.
    comm : mpi4py.MPI.Comm or None
        The ranks that call this (rank 0 writes); ``None`` for serial.

    Returns
    -------
    pathlib.Path
        The collection.

    Raises
    ------
    ValueError
        A name without ``.pvd``, a time that is not finite or not increasing (every rank).
    OSError
        The write failed (on rank 0; the others raise
        :class:`~sphpetsc.collective.RankError`).
    """
    comm_ = SELF if comm is None else comm
    main = Path(os.fspath(path))
    if main.suffix.lower() != ".pvd":
        raise ValueError(f"write_collection: {main.name!r} does not end in .pvd")
    times = [float(t) for t, _ in entries]
    if not all(math.isfinite(t) for t in times) or any(b <= a for a, b in
                                                        zip(times, times[1:])):
        raise ValueError(f"write_collection: times must be finite and increasing: {times}")
    err = None
    if comm_.Get_rank() == 0:
        try:
            root = ET.Element("VTKFile", type="Collection", version="0.1")
            coll = ET.SubElement(root, "Collection")
            for t, name in zip(times, (f for _, f in entries)):
                rel = os.path.relpath(os.path.abspath(name), os.path.abspath(main.parent))
                ET.SubElement(coll, "DataSet", timestep=repr(t), group="", part="0",
                              file=Path(rel).as_posix())
            ET.indent(root)
            with atomic_write(main) as tmp:
                tmp.write_text('<?xml version="1.0"?>\n' + ET.tostring(root, "unicode") + "\n",
                               encoding="utf-8")
        except Exception as exc:
            err = exc
    agree(comm_, err, "output")
    return main


def read_collection(path: PathLike) -> list[tuple[float, Path]]:
    """The ``(time, file)`` entries of a ``.pvd`` collection, files resolved against its
    folder."""
    main = Path(os.fspath(path))
    root = ET.parse(main).getroot()
    return [(float(d.get("timestep")), main.parent / d.get("file"))
            for d in root.iter("DataSet")]
