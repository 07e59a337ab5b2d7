"""Files that never appear half-written: :func:`atomic_write` (a hidden temporary name,
flushed, then :func:`os.replace`-d into place), and the JSON and figure writers built on it."""

from __future__ import annotations

import contextlib
import json
import os
import secrets
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any, Union

import numpy as np

__all__ = [
    "PathLike",
    "atomic_write",
    "fsync_dir",
    "fsync_file",
    "remove_quietly",
    "save_figure",
    "temp_path",
    "write_json",
]

PathLike = Union[str, "os.PathLike[str]"]


def temp_path(path: Path) -> Path:
    """A hidden, unique temporary name next to ``path`` that keeps its extension.

    ``out/u.vtu`` → ``out/.u.tmp-<pid>-<random>.vtu`` (so meshio still recognises the format).
    """
    tag = f"{os.getpid()}-{secrets.token_hex(4)}"
    return path.with_name(f".{path.stem}.tmp-{tag}{path.suffix}")


def remove_quietly(path: Path | None) -> None:
    """Delete ``path`` if it exists; never raise."""
    if path is None:
        return
    with contextlib.suppress(OSError):
        os.remove(path)


def fsync_file(path: Path) -> None:
    """Flush a finished file to disk, so that a crash after the rename cannot leave it empty."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def fsync_dir(path: Path) -> None:
    """Best-effort flush of a directory entry (a rename); ignored where unsupported."""
    with contextlib.suppress(OSError):
        fd = os.open(path, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


@contextlib.contextmanager
def atomic_write(path: PathLike) -> Iterator[Path]:
    """Write a file atomically: yield a temporary path, rename it onto ``path`` on success.

    The temporary file lives in the same directory (so the rename is atomic) under a hidden
    name that keeps the real extension, e.g. ``.u.tmp-1234-9f3a0c1e.vtu`` for ``u.vtu``.

    Parameters
    ----------
    path : str or os.PathLike
        The final file name. Its directory must exist.

    Yields
    ------
    pathlib.Path
        Where the caller writes the content.

    Raises
    ------
    FileNotFoundError
        If the block exits normally without having created the temporary file.

    Notes
    -----
    On normal exit the temporary file is flushed to disk and :func:`os.replace`-d onto
    ``path``; on an exception it is removed and the exception re-raised. Either way ``path``
    holds a complete file: the old one or the new one, never a partial one.

    Examples
    --------
    >>> with atomic_write("result.txt") as tmp:  # doctest: +SKIP
    ...     tmp.write_text("done\\n")
    """
    path = Path(path)
    tmp = temp_path(path)
    try:
        yield tmp
        if not tmp.exists():
            raise FileNotFoundError(f"atomic_write({str(path)!r}): nothing was written to {tmp}")
        fsync_file(tmp)
        os.replace(tmp, path)
    except BaseException:
        remove_quietly(tmp)
        raise
    fsync_dir(path.parent)


def _to_builtin(obj: Any) -> Any:
    """Recursively turn numpy scalars/arrays (and paths, tuples, sets) into JSON types."""
    if isinstance(obj, Mapping):
        return {_to_builtin_key(k): _to_builtin(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_to_builtin(v) for v in obj]
    if isinstance(obj, (set, frozenset)):
        return [_to_builtin(v) for v in sorted(obj, key=repr)]
    if isinstance(obj, np.ndarray):
        return _to_builtin(obj.tolist())
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    return obj


def _to_builtin_key(key: Any) -> Any:
    """A dict key JSON accepts (numpy scalar keys become Python scalars)."""
    if isinstance(key, np.generic):
        return key.item()
    if isinstance(key, os.PathLike):
        return os.fspath(key)
    return key


def save_figure(fig: Any, path: PathLike, dpi: int = 110) -> Path:
    """Save a matplotlib figure as PNG atomically (never a half-written picture); call on one
    rank. The figure is closed afterwards."""
    import matplotlib.pyplot as plt

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        with atomic_write(path) as tmp:
            fig.savefig(tmp, dpi=dpi, format="png")
    finally:
        plt.close(fig)
    return path


def write_json(path: PathLike, obj: Any) -> Path:
    """Write ``obj`` as JSON (indent 2, trailing newline), atomically.

    Parameters
    ----------
    path : str or os.PathLike
        Output file; missing parent folders are created.
    obj : Any
        JSON-serialisable data; numpy scalars and arrays (also nested, also as dict keys)
        are converted to Python numbers and lists, paths to strings.

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    text = json.dumps(_to_builtin(obj), indent=2) + "\n"
    with atomic_write(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return path
