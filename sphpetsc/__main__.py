"""``python -m sphpetsc``: see :mod:`sphpetsc.cli.main`.

After the run the process ends without Python's teardown of its modules (numba's,
llvmlite's, scipy's, PETSc's objects): PETSc and MPI are finalised (``-log_view`` and the
like still print), the streams flushed, and the process exits with the run's code. That
teardown took 2-3 s of a default run's process wall under load, outside the in-process
time (docs/results/startup/startup.md). A PETSc or mpi4py without these entry points
exits the usual way.
"""

import atexit
import os
import sys

_CODE = [1]  # an exception that escapes main() ends the process with 1


def _exit_now() -> None:
    """Registered before PETSc and MPI start, so it runs after their own exit handlers."""
    petsc = sys.modules.get("petsc4py.PETSc")
    mpi = sys.modules.get("mpi4py.MPI")
    finalize = getattr(petsc, "_finalize", None)  # petsc4py's own exit handler
    if mpi is None or (petsc is not None and finalize is None):
        return
    for stream in (sys.stdout, sys.stderr):
        stream.flush()
    if petsc is not None:
        finalize()
    if mpi.Is_initialized() and not mpi.Is_finalized():
        mpi.Finalize()
    for stream in (sys.stdout, sys.stderr):
        stream.flush()
    os._exit(_CODE[0])


atexit.register(_exit_now)

from sphpetsc.cli.main import main  # noqa: E402

_CODE[0] = main()
sys.exit(_CODE[0])
