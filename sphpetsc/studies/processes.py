"""Processes below a job: what a test or a study kills when an ``mpiexec`` job hangs.

``timeout`` ends mpiexec, which ends its ranks; a rank stuck in a collective can outlive
both, so whoever started the job collects the pids below it first (:func:`descendants`)
and kills those that are left.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["descendants", "shell_exports"]


def shell_exports(path: str | Path) -> dict[str, str]:
    """The variables a shell file sets with ``export NAME=value`` lines (comments and
    other lines skipped): how tests and benchmarks read ``scripts/mpienv``, the one copy of
    the MPI environment (Open MPI as root, oversubscription, one thread)."""
    import re
    import shlex

    env: dict[str, str] = {}
    for line in Path(path).read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if line.startswith("export "):
            for word in shlex.split(line[len("export "):]):
                key, eq, value = word.partition("=")
                if eq and re.fullmatch(r"[A-Za-z_]\w*", key):
                    env[key] = value
    return env


def descendants(pid: int) -> list[int]:
    """All processes below ``pid`` (read from ``/proc``; empty where there is none).

    Parameters
    ----------
    pid : int
        The process whose children, grandchildren, ... are wanted (an mpiexec).

    Returns
    -------
    list of int
        Their pids, parents before their children.
    """
    by_parent: dict[int, list[int]] = {}
    proc = Path("/proc")
    for d in proc.iterdir() if proc.is_dir() else ():
        if d.name.isdigit():
            try:
                ppid = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            by_parent.setdefault(ppid, []).append(int(d.name))
    out, todo = [], [pid]
    while todo:
        kids = by_parent.get(todo.pop(), [])
        out += kids
        todo += kids
    return out
