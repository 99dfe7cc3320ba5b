"""Plays a bag (any format `feature_localizer.io` reads) onto the ROS graph with its timing.

Parameters (read-only unless marked live):

- ``bag``: a bag path, or a dataset folder (its ``bag/`` or ``bag.bag``).
- ``rate`` (live): playback speed factor, > 0 (default 1.0).
- ``start_offset``: seconds of the bag to skip from its first message (default 0).
- ``loop``: start again at the end (default false).
- ``topics``: topics to play (default: all).
- ``publish_clock``: publish the bag time on ``/clock`` before each message, for nodes running
  with ``use_sim_time`` (default true).
- ``wait_for_topics``: do not start before each of these topics has a subscriber, for at most
  ``wait_timeout`` seconds (default: none), so that a whole graph started together sees the
  first frame. For a topic this node plays, that is a subscription its publisher is matched
  with (DDS has connected the two, so the first message reaches it), not merely one the graph
  knows of.
- ``wait_for_nodes``: nor before each of these nodes (fully qualified names) has said its
  inputs are matched (`feature_localizer.nodes.readiness`), within the same ``wait_timeout``:
  the links between other nodes (undistortion → evaluator) are then connected too.
- ``exit_when_done``: end the process when the bag is played (default true).
- ``pace_topic``: play the frames as fast as the graph takes them instead of at their times: a
  ``FrameStatistics`` topic (a localizing node's ``~/stats``); at most ``pace_ahead`` frames
  (default 2: one being localized, one waiting) are out beyond the newest one it has
  reported, and one it has not reported within ``pace_timeout`` seconds (default 5) is given
  up on, counted and warned about. Other topics play in bag order between the frames; ``rate``
  has no effect. Replay waits for the topic's publisher before it starts, and warns of a
  best-effort frame subscriber (a frame it misses is not sent again; ``launch --paced`` makes
  them reliable). '' (default): off.

A damaged bag is played up to the damage, which is reported (log and ``~/done``).

Topic names are the bag's; remap them as usual (``--ros-args -r /cam0/image_raw:=/cam/image``).
Messages are published as the serialized bytes the bag stores (ROS 1 messages are converted to
their ROS 2 types first), so replay neither decodes nor re-encodes images. Just before each
frame it publishes a ``FrameTiming`` on ``/frame_timing`` (the frame's stamp, read from its
serialized header, and the wall time it went out), from which the localizing nodes measure the
latency the graph adds. When done, it logs and publishes a summary on ``~/done``
(``std_msgs/String``, transient local).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
import importlib
from pathlib import Path
import threading
import time
from typing import Any

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Header, String

from feature_localizer.io.bag_reader import BagReader, IMAGE_TYPES
from feature_localizer.io.bag_recovery import BagDamagedError
from feature_localizer.io.dataset import find_bag, is_dataset
from feature_localizer.msg import FrameStatistics, FrameTiming
from feature_localizer.nodes import frame_timing
from feature_localizer.nodes.health import NodeHealth
from feature_localizer.nodes.node_runner import run_node
from feature_localizer.nodes.parameters import (
    finite,
    NodeParameters,
    non_empty,
    ParameterError,
    ParameterSpec,
    positive,
)
from feature_localizer.nodes.qos import MOCAP_DEPTH
from feature_localizer.nodes.readiness import AnnouncedNodes

NODE_NAME = 'bag_replay_node'
#: Longest single sleep while waiting for a message's time, so a stop request is seen quickly.
SLEEP_SLICE_S = 0.05
#: History of each frame topic's publisher (messages of 100s of KB).
IMAGE_DEPTH = 10

PARAMETERS = (
    ParameterSpec('bag', '', 'bag path, or a dataset folder (its bag/ or bag.bag)',
                  read_only=True, check=non_empty),
    ParameterSpec('rate', 1.0, 'playback speed factor (> 0), settable while playing', low=0.0,
                  high=1000.0, check=positive),
    ParameterSpec('start_offset', 0.0, 'seconds of the bag to skip from its first message',
                  read_only=True, low=0.0, check=finite),
    ParameterSpec('loop', False, 'start again at the end', read_only=True),
    ParameterSpec('topics', [], 'topics to play (default: all)', read_only=True),
    ParameterSpec('publish_clock', True, 'publish the bag time on /clock before each message',
                  read_only=True),
    ParameterSpec('wait_for_topics', [], 'topics that must have a subscriber before playing',
                  read_only=True),
    ParameterSpec('wait_for_nodes', [], 'nodes (fully qualified names) that must have said '
                  'their inputs are matched before playing', read_only=True),
    ParameterSpec('wait_timeout', 30.0, 'longest wait for wait_for_topics and wait_for_nodes, '
                  'seconds',
                  read_only=True, low=0.0, check=finite),
    ParameterSpec('exit_when_done', True, 'end the process when the bag is played',
                  read_only=True),
    ParameterSpec('pace_topic', '', 'FrameStatistics topic of the node that takes the frames: '
                  "play them as fast as it reports them ('' to play at the bag's times)",
                  read_only=True),
    ParameterSpec('pace_ahead', 2, 'with pace_topic: frames out beyond the newest reported',
                  read_only=True, low=1, high=100),
    ParameterSpec('pace_timeout', 5.0, 'with pace_topic: seconds to wait for a report before '
                  'giving up on a frame', read_only=True, low=0.0, check=positive),
)


class FramePacer:
    """Holds the frames back until the graph has taken those before them (``pace_topic``).

    A report (a ``FrameStatistics`` stamp) acknowledges every frame sent up to its stamp, so a
    frame the localizing node dropped is acknowledged by the next one it processed. Safe to
    use from the replay thread (`wait_turn`, `sent`) and the executor (`reported`).
    """

    def __init__(self, ahead: int, timeout_s: float) -> None:
        self.ahead, self.timeout_s = ahead, timeout_s
        self._outstanding: deque[int] = deque()  # stamps (ns) of frames sent, not reported
        self._changed = threading.Condition()
        #: Frames given up on: not reported within the timeout.
        self.given_up = 0

    def reported(self, stamp_ns: int) -> None:
        """Take the report of the frame stamped ``stamp_ns``: it and those before are done."""
        with self._changed:
            while self._outstanding and self._outstanding[0] <= stamp_ns:
                self._outstanding.popleft()
            self._changed.notify_all()

    def sent(self, stamp_ns: int) -> None:
        """Note that the frame stamped ``stamp_ns`` went out."""
        with self._changed:
            self._outstanding.append(stamp_ns)

    def restart(self) -> None:
        """Forget the frames out (the bag starts again: its stamps go back)."""
        with self._changed:
            self._outstanding.clear()

    def wait_turn(self, stop: threading.Event) -> bool:
        """Wait until another frame may go out; False if one was given up on meanwhile."""
        gave_up, oldest, deadline = False, None, 0.0
        with self._changed:
            while len(self._outstanding) >= self.ahead and not stop.is_set():
                if self._outstanding[0] != oldest:  # a new oldest frame: its wait begins
                    oldest, deadline = self._outstanding[0], time.monotonic() + self.timeout_s
                left = deadline - time.monotonic()
                if left <= 0.0:
                    self._outstanding.popleft()
                    self.given_up += 1
                    gave_up = True
                    continue
                self._changed.wait(min(left, SLEEP_SLICE_S))  # a stop is seen within a slice
        return not gave_up


def message_class(msgtype: str) -> Any:
    """Return the rclpy class of ``pkg/msg/Type``, or None if its package is not installed."""
    package, _, name = msgtype.partition('/msg/')
    try:
        return getattr(importlib.import_module(f'{package}.msg'), name)
    except (ImportError, AttributeError):
        return None


class BagReplayNode(Node):
    """Publishes a bag's messages at their recorded times (scaled by ``rate``)."""

    #: Set at the end of construction (by the concrete node's constructor). rclpy's context
    #: destroys every node it made at shutdown, also one whose constructor raised (Kilted):
    #: such a node has nothing to finish.
    _constructed = False

    def __init__(self, **options: Any) -> None:
        """Build the node; ``options`` go to rclpy's ``Node`` (`node_container`: cli_args)."""
        super().__init__(NODE_NAME, **options)
        self.parameters = NodeParameters(self, PARAMETERS)
        p = self.parameters
        self.start_offset, self.loop = p['start_offset'], p['loop']
        self.publish_clock, self.wait_for_topics = p['publish_clock'], p['wait_for_topics']
        self.wait_for_nodes = p['wait_for_nodes']
        self.wait_timeout, self.exit_when_done = p['wait_timeout'], p['exit_when_done']
        self.bag_path = find_bag(Path(p['bag'])) if is_dataset(p['bag']) else Path(p['bag'])
        with BagReader(self.bag_path) as reader:
            available = reader.topics
            self.bag_start_ns = reader.start_time_ns or 0
            length_s = ((reader.end_time_ns or self.bag_start_ns) - self.bag_start_ns) * 1e-9
        if self.start_offset > length_s:
            raise ParameterError('start_offset', f'{self.start_offset:g} s is beyond the end of '
                                 f'{self.bag_path} ({length_s:.3f} s long): nothing to play')
        unknown = sorted(set(p['topics']) - set(available))
        if unknown:
            raise ParameterError('topics', f"{', '.join(unknown)} not in {self.bag_path}; it has "
                                 f"{', '.join(sorted(available))}")
        self.topics = p['topics'] or sorted(available)
        self.health = NodeHealth(self)
        self.skipped_types: set[str] = set()
        #: Set when the bag has been played and the process should end (`run_node`).
        self.exit_requested = threading.Event()

        self._players = {}
        for topic in self.topics:
            msgtype = available[topic].msgtype
            kind = message_class(msgtype)
            if kind is None:
                self.skipped_types.add(msgtype)
                self.get_logger().warning(f'{topic}: no Python message class for {msgtype} '
                                          'here; not played')
                continue
            # frames may be dropped by a slow subscriber (it takes the newest), small messages
            # such as mocap poses should all arrive: a deep history lets a busy reader catch up
            depth = IMAGE_DEPTH if msgtype in IMAGE_TYPES else MOCAP_DEPTH
            self._players[topic] = self.create_publisher(
                kind, topic, QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE))
        self._clock_out = (self.create_publisher(Clock, '/clock', 10) if self.publish_clock
                           else None)
        # when each frame went out, in wall time, for the graph's latency (FrameStatistics)
        self._frame_topics = {topic for topic in self._players
                              if available[topic].msgtype in IMAGE_TYPES}
        self._timing_out = self.create_publisher(FrameTiming, frame_timing.TOPIC,
                                                 frame_timing.QOS)
        latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self._done = self.create_publisher(String, '~/done', latched)
        self._pacer: FramePacer | None = None
        if p['pace_topic']:
            self._pacer = FramePacer(p['pace_ahead'], p['pace_timeout'])
            self._pace_in = self.create_subscription(FrameStatistics, p['pace_topic'],
                                                     self._on_report, 50)
        self._announced = AnnouncedNodes(self) if self.wait_for_nodes else None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._play, name='replay', daemon=True)
        self._thread.start()
        self._constructed = True

    def finish(self) -> None:
        """Stop playing."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=5.0)

    def destroy_node(self) -> None:
        """Stop playing (if constructed), then destroy the node."""
        if self._constructed:
            self.finish()
        super().destroy_node()

    @property
    def published(self) -> int:
        """Messages played so far."""
        return self.health.counter('messages played')

    def _subscribed(self, topic: str) -> bool:
        player = self._players.get(topic)
        if player is not None:
            return player.get_subscription_count() > 0  # matched, not only discovered
        return self.count_subscribers(topic) > 0

    def _waiting_for(self) -> list[str]:
        """Return what the replay still waits for before it plays (`wait_for_topics`, ...)."""
        waiting = [t for t in self.wait_for_topics if not self._subscribed(t)]
        if self._pacer is not None and self._pace_in.get_publisher_count() == 0:
            waiting.append(f"{self.parameters['pace_topic']} (its publisher)")
        if self._announced is not None:
            waiting += [f'{name} (its inputs)'
                        for name in self._announced.missing(self.wait_for_nodes)]
        return waiting

    def _wait_for_subscribers(self) -> None:
        deadline = time.monotonic() + self.wait_timeout
        while not self._stop.is_set():
            waiting = self._waiting_for()
            if not waiting:
                return
            if time.monotonic() > deadline:
                self.get_logger().warning(f"still waiting for {', '.join(waiting)} after "
                                          f'{self.wait_timeout:g} s; playing anyway')
                return
            time.sleep(SLEEP_SLICE_S)
        if waiting := self._waiting_for():
            self.get_logger().warning(f"stopped while waiting for {', '.join(waiting)}")

    def _warn_of_lossy_frame_subscribers(self) -> None:
        """Paced, warn of best-effort frame subscribers: a frame one misses is lost for good."""
        for topic in sorted(self._frame_topics):
            lossy = sum(info.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT
                        for info in self.get_subscriptions_info_by_topic(topic))
            if lossy:
                self.get_logger().warning(
                    f'{topic} has {lossy} best-effort subscriber(s): a frame one misses is '
                    'given up after pace_timeout; make them reliable (image_reliability)')

    def _play(self) -> None:
        damage = None
        try:
            self._wait_for_subscribers()
            if self._pacer is not None:
                self._warn_of_lossy_frame_subscribers()
            while not self._stop.is_set():
                if self._pacer is not None:
                    self._pacer.restart()
                damage = self._play_once()
                if not self.loop or damage is not None:
                    break
            summary = (f'played {self.published} messages of {len(self._players)} topics '
                       f'from {self.bag_path}')
            if damage is not None:
                summary += f'; the bag is damaged, played up to the damage: {damage}'
                self.get_logger().error(summary)
            else:
                self.get_logger().info(summary)
            self._done.publish(String(data=summary))
        except Exception as err:  # noqa: BLE001 - reported, then the process ends
            self.get_logger().error(f'replay stopped: {err}')
        if self.exit_when_done and not self._stop.is_set():
            self.exit_requested.set()

    def _play_once(self) -> BagDamagedError | None:
        """Play the bag once; return its damage, if reading stopped at one."""
        first_ns = self.bag_start_ns + round(self.start_offset * 1e9)
        wall_start = time.monotonic()
        bag_clock_ns = first_ns
        rate = self.parameters['rate']
        with BagReader(self.bag_path) as reader:
            for item, data in reader.serialized_messages(list(self._players), strict=False):
                if item.timestamp_ns < first_ns:
                    continue
                frame = item.topic in self._frame_topics
                if self._pacer is not None:
                    if frame:
                        self._wait_for_turn(self._pacer)
                else:
                    if self.parameters['rate'] != rate:  # a live change: from here, new speed
                        wall_start = time.monotonic()
                        first_ns, rate = bag_clock_ns, self.parameters['rate']
                    due = wall_start + (item.timestamp_ns - first_ns) / 1e9 / rate
                    while not self._stop.is_set() and (left := due - time.monotonic()) > 0:
                        time.sleep(min(left, SLEEP_SLICE_S))
                if self._stop.is_set():
                    return None
                bag_clock_ns = item.timestamp_ns
                if self._clock_out is not None:
                    clock = Clock()
                    clock.clock.sec, clock.clock.nanosec = divmod(item.timestamp_ns, 10**9)
                    self._clock_out.publish(clock)
                stamp = frame_timing.serialized_stamp(data) if frame else None
                if stamp is not None:  # the timing first, on the wire before the frame
                    self._timing_out.publish(frame_timing.timing_message(Header(stamp=stamp),
                                                                         'replay'))
                self._players[item.topic].publish(data)
                if stamp is not None and self._pacer is not None:
                    self._pacer.sent(frame_timing.nanoseconds(stamp))
                self.health.count('messages played')
            return reader.damage


    def _on_report(self, msg: FrameStatistics) -> None:
        if self._pacer is not None:
            self._pacer.reported(frame_timing.nanoseconds(msg.header.stamp))

    def _wait_for_turn(self, pacer: FramePacer) -> None:
        if not pacer.wait_turn(self._stop):
            self.health.skip('frames not reported', f'no report on '
                             f"{self.parameters['pace_topic']} within {pacer.timeout_s:g} s; "
                             'playing on')


def main(args: Sequence[str] | None = None) -> int:
    """Run the node until the bag is played (or Ctrl-C); exit status 1 on a bad parameter."""
    return run_node(BagReplayNode, NODE_NAME, args)
