"""Where the output goes: the main file for a name and a number of ranks, the pieces'
names, and the check, before a long solve, that the folder can take the files."""

from __future__ import annotations

import errno
import os
import secrets
from pathlib import Path
from typing import TYPE_CHECKING, Any

from sphpetsc.collective import SELF, collective_errors
from sphpetsc.io.files import PathLike, remove_quietly

if TYPE_CHECKING:  # pragma: no cover
    from mpi4py import MPI

__all__ = ["DEFAULT_STEM", "OutputNotWritableError", "check_writable", "piece_name",
           "resolve_output"]

#: Default file name inside an output folder, by number of ranks (1 → vtu, more → pvtu).
DEFAULT_STEM = "solution"


def resolve_output(path: PathLike, nranks: int, create: bool = False) -> Path:
    """The main output file for a user-given name and a number of ranks.

    Parameters
    ----------
    path : str or os.PathLike
        A ``.vtu`` or ``.pvtu`` file name, or a folder (an existing directory, or a name
        ending in ``/``), in which the file is called ``solution.vtu`` (1 rank) or
        ``solution.pvtu`` (several ranks).
    nranks : int
        Number of MPI ranks that will write.
    create : bool
        Create missing folders (the writer does; a caller that only checks a name early
        does not, so that a run that fails later leaves nothing behind).

    Returns
    -------
    pathlib.Path
        The ``.vtu`` (1 rank, ``.vtu`` asked for) or ``.pvtu`` file. With several ranks a
        ``.vtu`` name becomes the ``.pvtu`` of the same stem; with 1 rank a ``.pvtu`` name is
        kept (a pvtu with one piece).

    Raises
    ------
    ValueError
        For any other extension (or a non-existing name without extension or trailing ``/``).
    """
    if nranks < 1:
        raise ValueError(f"nranks must be >= 1, got {nranks}")
    text = os.fspath(path)
    p = Path(text).expanduser()
    is_folder = p.is_dir() or text.endswith(("/", os.sep))
    if is_folder:
        if create:
            p.mkdir(parents=True, exist_ok=True)
        return p / (DEFAULT_STEM + (".vtu" if nranks == 1 else ".pvtu"))
    suffix = p.suffix.lower()
    if suffix == ".vtu":
        if nranks > 1:
            p = p.with_suffix(".pvtu")
    elif suffix != ".pvtu":
        raise ValueError(
            f"cannot write output to {text!r}: use a .vtu or .pvtu file name, or a folder "
            "(an existing one, or a name ending in '/')"
        )
    if create:
        p.parent.mkdir(parents=True, exist_ok=True)
    return p


class OutputNotWritableError(OSError, ValueError):
    """The output folder cannot take files (read-only, no permission, full): one line that
    names the folder, the cause and the fix. An ``OSError`` and a ``ValueError`` (bad input)."""


#: Causes of a failed probe file, by errno.
_CAUSES = {errno.EROFS: "read-only file system", errno.EACCES: "permission denied",
           errno.EPERM: "permission denied", errno.ENOSPC: "no space left on the device",
           errno.EDQUOT: "disk quota exceeded", errno.EFBIG: "file too large"}


def _existing_folder(folder: Path) -> Path:
    """The folder itself, or its nearest existing ancestor (the writer makes the rest)."""
    f = folder.absolute()
    while not f.exists() and f != f.parent:
        f = f.parent
    return f


def check_writable(path: PathLike, comm: MPI.Comm | None = None) -> Path:
    """Check, before a long solve, that the output can be written (collective over ``comm``).

    Every rank creates (and removes) a one-byte hidden file in the folder that will hold
    the output, or in its nearest existing ancestor when the folder does not exist yet
    (the writer creates it; nothing is created here), so a read-only, forbidden or full
    folder is found in seconds, not after the solve.

    Parameters
    ----------
    path : str or os.PathLike
        The output name, as for :func:`write_solution` (a ``.vtu``/``.pvtu`` file or a
        folder).
    comm : mpi4py.MPI.Comm or None
        The ranks that will write (``None``: serial).

    Returns
    -------
    pathlib.Path
        The main output file (:func:`resolve_output` for ``comm``'s size).

    Raises
    ------
    OutputNotWritableError
        One line: the folder, why (read-only file system, permission denied, no space …)
        and what to do; on the ranks that did not fail themselves a
        :class:`~sphpetsc.collective.RankError` naming the rank that did.
    ValueError
        A bad output name (:func:`resolve_output`).

    Examples
    --------
    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as d:
    ...     check_writable(d + "/new/run.vtu").name
    'run.vtu'
    """
    comm_: Any = SELF if comm is None else comm
    with collective_errors(comm_, "output"):
        main = resolve_output(path, comm_.Get_size())
        folder = _existing_folder(main.parent)
        if not folder.is_dir():
            raise OutputNotWritableError(
                f"cannot write output {os.fspath(main)!r}: {os.fspath(folder)!r} is not a "
                "folder; choose another output name")
        probe = folder / f".{main.name}.writable-{secrets.token_hex(4)}-{comm_.Get_rank()}"
        try:
            fd = os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
            try:
                os.write(fd, b"\0")
            finally:
                os.close(fd)
        except OSError as exc:
            cause = _CAUSES.get(exc.errno or 0, exc.strerror or type(exc).__name__)
            raise OutputNotWritableError(
                f"cannot write output {os.fspath(main)!r}: folder {os.fspath(folder)!r} is not "
                f"writable ({cause}); choose another output folder or make this one "
                "writable") from None
        finally:
            remove_quietly(probe)
    return main


def piece_name(main: Path, rank: int) -> str:
    """File name (no folder) of rank ``rank``'s piece of the pvtu ``main``."""
    return f"{main.stem}_{rank:04d}.vtu"
