"""One detection at a time in a second process, for re-anchoring a track while it is followed.

A frame's detection (feature detection, matching, the homography, the pose and its checks) is
mostly OpenCV work, which runs without Python's global lock, but not only: its Python parts
(guided matching's neighbourhoods, the decomposition, the checks) held the lock for tens of
milliseconds, and a frame tracked beside them waited for it each time it came back from
OpenCV. On a second thread, in the evaluator graph at 1× (ORB, survey_30hz), the tracked
frames' median latency was 19 ms, and with the graph paced as fast as it took frames it gave
0.73 of offline throughput; with the detections in order on the worker instead, 15.0 ms and
0.90, but frames dropped behind each detection (839 poses of 901). So the detection runs in a
process of its own, which holds its own copy of the localizer, and only the frame, its prior
and the result (about 50 KB) cross over.

`BackgroundDetection` holds at most one detection; its result is taken when done (`poll`), or
waited for when the track cannot go on without it. The process is started from a fork server
(`multiprocessing`'s ``forkserver``: a clean interpreter, never a fork of a process with ROS's
threads), ahead of the first detection (`BackgroundDetection.prepare`) or by it; it builds its
detector from ``constants`` (given once: the map, the camera) and ``settings`` (given with each
item: what may change while the localizer runs), and builds it again when the settings change.
It runs at a lower scheduling priority than the process that tracks (`BACKGROUND_NICENESS`) and
ignores the terminal's Ctrl-C (its parent's end stops it).
"""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
import multiprocessing
import os
import signal
from typing import Any, Generic, TypeVar

#: How much lower the detection process's scheduling priority is than the tracking's (a nice
#: increment). On two cores shared with the rest of the graph, a re-anchor at equal priority
#: stretched the tracked frames beside it past the camera's period: at 10, SIFT at 1x on
#: survey_30hz dropped 32-40 single frames instead of 64-71 (runs of
#: `benchmarks/graph_benchmark.py`'s graph, the detection then on a thread). The detection
#: takes longer; the track it re-anchors lasts.
BACKGROUND_NICENESS = 10

Result = TypeVar('Result')
Item = TypeVar('Item')
#: Builds a detector from the constants and the settings (a module-level function: it is
#: pickled by name into the detection process).
MakeDetector = Callable[[Any, Any], Callable[[Any], Any]]


class DetectionProcessError(RuntimeError):
    """The detection process ended before it gave a result (killed, out of memory)."""


class BackgroundDetection(Generic[Item, Result]):
    """At most one detection running in a second process, and what it was given."""

    def __init__(self, make_detector: MakeDetector, constants: Any) -> None:
        self._make_detector = make_detector
        self._constants = constants
        self._executor: ProcessPoolExecutor | None = None
        self._pending: tuple[Item, Future[Result]] | None = None

    @property
    def pending(self) -> bool:
        """Whether a detection was started and its result not taken."""
        return self._pending is not None

    def start(self, item: Item, settings: Any) -> None:
        """Detect ``item`` in the detection process, with ``settings`` (ValueError if pending).

        ``settings`` (picklable, compared with ``==``) rebuild the process's detector when
        they differ from the last ones it was given.
        """
        if self._pending is not None:
            raise ValueError('a detection is already running')
        self._pending = (item, self._submitted(_detect, settings, item))

    def prepare(self, settings: Any) -> Future[None]:
        """Start the process and have it build its detector for ``settings``; do not wait.

        Else the first `start` does both: the process's start blocks its caller (the fork
        server's own start and its imports: 0.4 s, idle, for flight mode's re-anchoring), and
        the first detection waits for its detector. The future is done once it is built (or
        the build failed, which the first detection then does again, and says why).
        """
        return self._submitted(_prepare, settings)

    def _submitted(self, function: Callable[..., Any], *args: Any) -> Future[Any]:
        """Submit ``function(*args)`` to the process, started if it is not.

        Started again if it ended since the last detection (killed while idle, or its
        preparation failed): no detection was lost then, so none is reported.
        """
        try:
            return self._started().submit(function, *args)
        except BrokenProcessPool:
            self._stop(wait=False)
            return self._started().submit(function, *args)  # once: a new one is not broken

    def _started(self) -> ProcessPoolExecutor:
        """Return the process's executor, made if there is none (its process comes with it)."""
        if self._executor is None:
            context = multiprocessing.get_context('forkserver')
            context.set_forkserver_preload([self._make_detector.__module__])
            self._executor = ProcessPoolExecutor(
                max_workers=1, mp_context=context, initializer=_start_detection_process,
                initargs=(self._make_detector, self._constants))
        return self._executor

    def poll(self, wait: bool = False) -> tuple[Item, Result] | None:
        """Return the item and result of a finished detection (waited for if ``wait``), or None.

        A detection that raised raises here, once; `DetectionProcessError` if the process
        ended (the next `start` starts another).
        """
        if self._pending is None:
            return None
        item, future = self._pending
        if not (wait or future.done()):
            return None
        self._pending = None
        try:
            return item, future.result()
        except BrokenProcessPool as err:
            self._stop(wait=False)
            raise DetectionProcessError(f'the detection process ended: {err}') from err

    def cancel(self) -> None:
        """Forget the pending detection (it runs to its end; its result is dropped)."""
        if self._pending is not None:
            self._pending[1].cancel()
        self._pending = None

    def close(self) -> None:
        """Forget the pending detection and stop the process once it is done."""
        self.cancel()
        self._stop(wait=True)

    def _stop(self, wait: bool) -> None:
        if self._executor is not None:
            self._executor.shutdown(wait=wait, cancel_futures=True)
            self._executor = None


#: In the detection process: the function that builds its detector, the constants, and the
#: detector for the last settings.
_process_state: dict[str, Any] = {}


def _start_detection_process(make_detector: MakeDetector, constants: Any) -> None:
    """Set the detection process up (its first call): priority, signals, constants."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the terminal's Ctrl-C is for the parent
    try:
        os.nice(BACKGROUND_NICENESS)
    except OSError:  # not allowed here: run as it is
        pass
    _process_state.update(make=make_detector, constants=constants, settings=None,
                          detector=None)


def _detect(settings: Any, item: Any) -> Any:
    """Detect ``item`` in the detection process (its detector rebuilt for new settings)."""
    return _detector(settings)(item)


def _prepare(settings: Any) -> None:
    """Build the detection process's detector for ``settings`` (`BackgroundDetection.prepare`)."""
    _detector(settings)


def _detector(settings: Any) -> Callable[[Any], Any]:
    """Return the detection process's detector for ``settings``, built if they are new."""
    state = _process_state
    if state['detector'] is None or state['settings'] != settings:
        state['detector'] = state['make'](state['constants'], settings)
        state['settings'] = settings
    detector: Callable[[Any], Any] = state['detector']
    return detector
