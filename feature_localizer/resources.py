"""What this process holds: its resident memory, for the logs of map loading and the benchmarks."""

from __future__ import annotations

import os
from pathlib import Path
import resource


def resident_mib() -> float:
    """Return the process's resident set size now, MiB (its peak where /proc is missing)."""
    try:
        pages = int(Path('/proc/self/statm').read_text(encoding='ascii').split()[1])
    except (OSError, IndexError, ValueError):
        return peak_resident_mib()
    return pages * os.sysconf('SC_PAGE_SIZE') / 2 ** 20


def peak_resident_mib() -> float:
    """Return the process's peak resident set size so far, MiB (Linux reports KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
