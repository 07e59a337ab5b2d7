"""The machine a benchmark ran on: CPU, cores, memory, library versions, load, date."""

from __future__ import annotations

import os
import platform
import socket
from datetime import datetime, timezone
from typing import Any

import numpy as np

__all__ = ["load_average", "machine_info", "utc_now"]


def machine_info() -> dict:
    """CPU, cores, memory and library versions of this machine.

    Returns
    -------
    dict
        ``hostname``, ``cores``, ``python``, ``cpu`` and ``memory_gb`` (where ``/proc``
        has them), ``petsc``, ``numpy``, ``scipy``.
    """
    info: dict[str, Any] = {"hostname": socket.gethostname(), "cores": os.cpu_count(),
                            "python": platform.python_version()}
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    info["cpu"] = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    try:
        with open("/proc/meminfo") as fh:
            info["memory_gb"] = round(int(fh.readline().split()[1]) / 2**20, 1)
    except (OSError, ValueError, IndexError):
        pass
    try:
        from petsc4py import PETSc

        info["petsc"] = ".".join(str(v) for v in PETSc.Sys.getVersion())
    except ImportError:  # pragma: no cover - petsc4py is a dependency
        pass
    import scipy

    info["numpy"] = np.__version__
    info["scipy"] = scipy.__version__
    return info


def load_average() -> list[float]:
    """The 1-, 5- and 15-minute load averages (empty where the OS has none)."""
    try:
        return [round(v, 2) for v in os.getloadavg()]
    except OSError:  # pragma: no cover
        return []


def utc_now() -> str:
    """The time now, UTC, ISO 8601 to the second."""
    return datetime.now(timezone.utc).isoformat(timespec="seconds")
