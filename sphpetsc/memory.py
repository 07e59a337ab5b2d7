"""This process's memory: the one probe every report uses (Linux ``/proc``, else rusage)."""

from __future__ import annotations

import resource

__all__ = ["current_rss_mb", "peak_rss_mb", "reset_peak_rss"]


def _status_mb(field: str) -> float | None:
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith(field + ":"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return None


def peak_rss_mb() -> float:
    """Peak resident set size of this process in MiB (since start, or since the last
    :func:`reset_peak_rss`)."""
    v = _status_mb("VmHWM")
    if v is None:  # no /proc: ru_maxrss is in KiB on Linux
        v = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    return v


def current_rss_mb() -> float:
    """Resident set size now, in MiB (0 where ``/proc`` is missing)."""
    v = _status_mb("VmRSS")
    return 0.0 if v is None else v


def reset_peak_rss() -> bool:
    """Reset the high-water mark to the current RSS (Linux ≥ 4.0); False if not possible."""
    try:
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")
    except OSError:
        return False
    return True
