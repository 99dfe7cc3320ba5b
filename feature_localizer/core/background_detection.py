"""One detection at a time on a second thread, for re-anchoring a track while it is followed.

A frame's detection (feature detection, matching, the homography, the pose and its checks) is
mostly OpenCV work, which runs without Python's global lock, so on a second core it costs the
frames tracked meanwhile little; its thread runs at a lower priority than theirs
(`BACKGROUND_NICENESS`). `BackgroundDetection` holds at most one detection; its result is taken
when done (`poll`), or waited for when the track cannot go on without it.
"""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
import os
import threading
from typing import Generic, TypeVar

#: How much lower the detection thread's scheduling priority is than the tracking's (a nice
#: increment; Linux gives each thread its own). On two cores shared with the rest of the graph,
#: a re-anchor at equal priority stretched the tracked frames beside it past the camera's
#: period: at 10, SIFT at 1x on survey_30hz dropped 32-40 single frames instead of 64-71
#: (runs of `benchmarks/graph_benchmark.py`'s graph). The detection takes longer; the track
#: it re-anchors lasts.
BACKGROUND_NICENESS = 10

Result = TypeVar('Result')
Item = TypeVar('Item')


class BackgroundDetection(Generic[Item, Result]):
    """At most one ``detect(item)`` running on a worker thread, and what it was given."""

    def __init__(self) -> None:
        self._executor: ThreadPoolExecutor | None = None
        self._pending: tuple[Item, Future[Result]] | None = None

    @property
    def pending(self) -> bool:
        """Whether a detection was started and its result not taken."""
        return self._pending is not None

    def start(self, detect: Callable[[Item], Result], item: Item) -> None:
        """Run ``detect(item)`` on the worker thread (ValueError if one is pending)."""
        if self._pending is not None:
            raise ValueError('a detection is already running')
        if self._executor is None:
            self._executor = ThreadPoolExecutor(max_workers=1, thread_name_prefix='reanchor',
                                                initializer=_yield_to_tracking)
        self._pending = (item, self._executor.submit(detect, item))

    def poll(self, wait: bool = False) -> tuple[Item, Result] | None:
        """Return the item and result of a finished detection (waited for if ``wait``), or None.

        A detection that raised raises here, once.
        """
        if self._pending is None:
            return None
        item, future = self._pending
        if not (wait or future.done()):
            return None
        self._pending = None
        return item, future.result()

    def cancel(self) -> None:
        """Forget the pending detection (it runs to its end; its result is dropped)."""
        if self._pending is not None:
            self._pending[1].cancel()
        self._pending = None

    def close(self) -> None:
        """Forget the pending detection and stop the worker thread once it is done."""
        self.cancel()
        if self._executor is not None:
            self._executor.shutdown(wait=True, cancel_futures=True)
            self._executor = None


def _yield_to_tracking() -> None:
    """Lower the calling thread's scheduling priority by `BACKGROUND_NICENESS` (Linux)."""
    thread = threading.get_native_id()
    try:
        os.setpriority(os.PRIO_PROCESS, thread,
                       os.getpriority(os.PRIO_PROCESS, thread) + BACKGROUND_NICENESS)
    except (AttributeError, OSError):  # no per-thread priorities here: run as it is
        pass
