"""A node process's C heap: at most two malloc arenas.

glibc gives a thread whose allocation finds the arenas locked an arena of its own, up to eight
per core (mallopt(3)), and memory freed into an arena stays with the process. A flight-mode
node allocates detection's and matching's buffers on its worker, its re-anchoring thread,
OpenCV's and DDS's threads: looped for 5 minutes (SIFT, survey_30hz at 1×), the evaluator's
resident memory climbed in steps from 280 to 382 MiB and never came down; with two arenas
it rose and fell with each global search, between 227 and 318 MiB (``MALLOC_ARENA_MAX=2``:
228 and 356), back at 227–243 MiB between them for the first four minutes. So each node
executable sets ``M_ARENA_MAX`` to 2 before its threads start, unless ``MALLOC_ARENA_MAX`` is
set already; where the C library has no ``mallopt``, nothing.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os

#: mallopt's parameter number for the largest number of arenas (glibc's malloc.h).
M_ARENA_MAX = -8
#: Arenas a node process may have.
ARENAS = 2


def limit_malloc_arenas(arenas: int = ARENAS) -> bool:
    """Limit the process's malloc arenas to ``arenas``; whether that was done."""
    if 'MALLOC_ARENA_MAX' in os.environ:  # the user's choice
        return False
    name = ctypes.util.find_library('c')
    try:
        mallopt = getattr(ctypes.CDLL(name), 'mallopt', None) if name else None
    except OSError:
        return False
    return mallopt is not None and mallopt(M_ARENA_MAX, arenas) == 1
