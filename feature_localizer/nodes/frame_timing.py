"""Wall-clock timing of camera frames through the graph (`FrameTiming` on ``/frame_timing``).

A frame's stamp is bag time; what the graph adds is measured in wall time on the one machine.
bag_replay_node says when it published each frame, image_undistort_node when it published it
undistorted, and the localizing nodes put those beside their own moments (received, taken by
the worker, published) into `FrameStatistics`' latency fields.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass
import math
import struct
import threading
import time

from builtin_interfaces.msg import Time
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import Header

from feature_localizer.msg import FrameTiming

TOPIC = '/frame_timing'
#: Reliable: a timing is tiny, and a lost one leaves a frame's latency unknown.
QOS = QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE)
STAGES = ('replay', 'undistort')
#: Frames whose timings are kept, newest last (10 s at 30 Hz).
KEPT_FRAMES = 300


def timing_message(header: Header, stage: str) -> FrameTiming:
    """Return the timing of ``stage`` passing on the frame of ``header`` now.

    A stage sends it just before the frame (wall time, system clock), so that it is there
    when the frame is done downstream.
    """
    msg = FrameTiming()
    msg.header, msg.stage = header, stage
    msg.wall.sec, msg.wall.nanosec = divmod(time.time_ns(), 10**9)
    return msg


def serialized_stamp(data: bytes) -> Time | None:
    """Return the header stamp of a serialized (CDR) message that begins with a Header.

    None for data too short, or not little- or big-endian plain CDR.
    """
    if len(data) < 12 or data[0] != 0 or data[1] not in (0, 1):
        return None
    sec, nanosec = struct.unpack('<iI' if data[1] == 1 else '>iI', data[4:12])
    return Time(sec=sec, nanosec=nanosec)


def nanoseconds(stamp: Time) -> int:
    """Return a ``builtin_interfaces/Time`` in nanoseconds."""
    return int(stamp.sec) * 10**9 + int(stamp.nanosec)


class FrameTimings:
    """The stages' wall times of the last `KEPT_FRAMES` frames, by frame stamp (thread safe)."""

    def __init__(self) -> None:
        self._walls: OrderedDict[int, dict[str, int]] = OrderedDict()
        self._lock = threading.Lock()

    def add(self, msg: FrameTiming) -> None:
        """Keep a stage's timing (an unknown stage is ignored)."""
        if msg.stage not in STAGES:
            return
        key = nanoseconds(msg.header.stamp)
        with self._lock:
            self._walls.setdefault(key, {})[msg.stage] = nanoseconds(msg.wall)
            self._walls.move_to_end(key)
            while len(self._walls) > KEPT_FRAMES:
                self._walls.popitem(last=False)

    def of(self, stamp: Time) -> dict[str, int]:
        """Return the wall times (ns) the stages reported for the frame stamped ``stamp``."""
        with self._lock:
            return dict(self._walls.get(nanoseconds(stamp), {}))


@dataclass(frozen=True)
class FrameMoments:
    """A localizing node's own moments of a frame: wall time, ns."""

    received_ns: int
    taken_ns: int
    #: Decoding and undistorting it in this node (in-process undistortion), ms; else None.
    undistorted_here_ms: float | None = None


def latency_fields(walls: dict[str, int], moments: FrameMoments,
                   published_ns: int) -> dict[str, float]:
    """Return FrameStatistics' latency fields (ms) of a frame published at ``published_ns``.

    ``walls`` holds what the stages reported (`FrameTimings.of`); a field that needs one that
    did not report is NaN.
    """
    def ms(later: int | None, earlier: int | None) -> float:
        return math.nan if later is None or earlier is None else (later - earlier) / 1e6

    replay = walls.get('replay')
    in_process = moments.undistorted_here_ms is not None
    undistorted = None if in_process else walls.get('undistort')
    return {
        'undistort_ms': (moments.undistorted_here_ms if moments.undistorted_here_ms is not None
                         else ms(undistorted, replay)),
        'delivery_ms': ms(moments.received_ns, replay if in_process else undistorted),
        'queue_ms': ms(moments.taken_ns, moments.received_ns),
        'processing_ms': ms(published_ns, moments.taken_ns),
        'latency_ms': ms(published_ns, replay),
    }
