"""The command line under a file size limit (``tests/pipeline/test_faults.py``), as on a
full disk: the limit is set after MPI_Init (MPI's own shared-memory files are made at init
and would not survive it) and SIGXFSZ is ignored, so a write past it fails with EFBIG
instead of a core dump.

Arguments: LIMIT_BYTES, then the command line's own (``python -m sphpetsc ...``). Run
without ``-m mpi4py``: the command line's own exit status and message are under test.
"""

from __future__ import annotations

import resource
import runpy
import signal
import sys

from mpi4py import MPI  # noqa: F401  (MPI_Init before the limit)


def main() -> None:
    limit = int(sys.argv.pop(1))
    resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    sys.argv[0] = "sphpetsc"
    runpy.run_module("sphpetsc", run_name="__main__")


if __name__ == "__main__":
    main()
