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


def descendants_resident_mib() -> float:
    """Return the resident set size of this process's child processes and theirs, MiB.

    A flight-mode localizer's re-anchoring runs in such a process (`core.background_detection`,
    a child of the fork server, itself a child of this process). Read from ``/proc`` (each
    thread's ``children``); 0 where it cannot be read, and for a child that ended meanwhile.
    """
    total_pages, pending = 0, [os.getpid()]
    while pending:
        pid = pending.pop()
        try:
            tasks = list(Path(f'/proc/{pid}/task').iterdir())
        except OSError:
            continue
        for task in tasks:
            try:
                children = (task / 'children').read_text(encoding='ascii').split()
            except OSError:
                continue
            for child in children:
                try:
                    statm = Path(f'/proc/{child}/statm').read_text(encoding='ascii')
                    total_pages += int(statm.split()[1])
                except (OSError, IndexError, ValueError):
                    continue
                pending.append(int(child))
    return total_pages * os.sysconf('SC_PAGE_SIZE') / 2 ** 20


def peak_resident_mib() -> float:
    """Return the process's peak resident set size so far, MiB (Linux reports KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
