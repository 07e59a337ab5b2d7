"""Collective failure: when a step fails on one rank, every rank fails with it.

A rank that raises before a collective call leaves the others waiting in it for ever.
Every public call that can fail on one rank therefore runs its rank-local work inside
:func:`collective_errors`; one ``allgather`` afterwards tells every rank whether any rank
failed and why, and all raise together. Works with any object that has ``Get_rank``,
``Get_size`` and ``allgather`` (an mpi4py communicator, or :data:`SELF` for serial use).

No mpi4py here: this module sits below every layer (beside :mod:`sphpetsc.exceptions`), so
the numerical folders that must fail together, such as the particle readers, use it
without importing the parallel layer.
"""

from __future__ import annotations

from contextlib import contextmanager
from typing import Any, Iterator

__all__ = ["SELF", "RankError", "agree", "collective_errors"]


class RankError(RuntimeError):
    """Raised on every rank that did not fail itself when a step failed on another rank.

    ``rank`` is the first rank that failed; the message names it and what went wrong there.
    """

    def __init__(self, message: str, rank: int = -1):
        super().__init__(message)
        self.rank = rank


class _SelfComm:
    """A one-rank stand-in for a communicator (serial use without MPI)."""

    def Get_rank(self) -> int:
        return 0

    def Get_size(self) -> int:
        return 1

    def allgather(self, obj: Any) -> list[Any]:
        return [obj]

    def allreduce(self, obj: Any, op: Any = None) -> Any:
        return obj

    def bcast(self, obj: Any, root: int = 0) -> Any:
        return obj

    def Barrier(self) -> None:
        return None


#: The serial communicator stand-in.
SELF = _SelfComm()


def agree(comm: Any, err: BaseException | None, what: str = "") -> None:
    """Collective: all ranks learn whether any rank failed, and all raise together.

    A rank with an error re-raises its own; the others raise :class:`RankError` naming the
    first failing rank and its message (``what`` is prepended, e.g. ``"output"``).
    """
    comm = SELF if comm is None else comm
    msgs = comm.allgather(None if err is None else f"{type(err).__name__}: {err}")
    if err is not None:
        raise err
    for rank, msg in enumerate(msgs):
        if msg is not None:
            lead = f"{what} failed on rank {rank}" if what else f"rank {rank}"
            raise RankError(f"{lead}: {msg}", rank)


@contextmanager
def collective_errors(comm: Any, what: str = "") -> Iterator[None]:
    """Make a block's failure collective: if it raises on any rank, it raises on all.

    The block must not itself call collectives that a failing rank could skip. One
    ``allgather`` per use.

    Examples
    --------
    >>> with collective_errors(SELF):
    ...     x = 1
    >>> x
    1
    """
    err: BaseException | None = None
    try:
        yield
    except Exception as exc:
        err = exc
    agree(comm, err, what)
