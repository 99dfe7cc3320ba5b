"""Plays a bag (any format `feature_localizer.io` reads) onto the ROS graph with its timing.

Parameters (read-only unless marked live):

- ``bag``: a bag path, or a dataset folder (its ``bag/`` or ``bag.bag``).
- ``rate`` (live): playback speed factor, > 0 (default 1.0).
- ``start_offset``: seconds of the bag to skip from its first message (default 0).
- ``loop``: start again at the end (default false).
- ``topics``: topics to play (default: all).
- ``publish_clock``: publish the bag time on ``/clock`` before each message, for nodes running
  with ``use_sim_time`` (default true).
- ``wait_for_topics``: do not start before each of these topics (anywhere in the graph) has a
  subscriber, for at most ``wait_timeout`` seconds (default: none), so that a whole graph
  started together sees the first frame.
- ``exit_when_done``: end the process when the bag is played (default true).

Topic names are the bag's; remap them as usual (``--ros-args -r /cam0/image_raw:=/cam/image``).
Messages are published as the serialized bytes the bag stores (ROS 1 messages are converted to
their ROS 2 types first), so replay neither decodes nor re-encodes images. When done, it logs
and publishes a summary on ``~/done`` (``std_msgs/String``, transient local).
"""

from __future__ import annotations

from collections.abc import Sequence
import importlib
from pathlib import Path
import threading
import time
from typing import Any

from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from std_msgs.msg import String

from feature_localizer.errors import ConfigError
from feature_localizer.io.bag_reader import BagReader
from feature_localizer.io.dataset import find_bag, is_dataset
from feature_localizer.nodes.node_runner import run_node

NODE_NAME = 'bag_replay_node'
#: Longest single sleep while waiting for a message's time, so a stop request is seen quickly.
SLEEP_SLICE_S = 0.05


def message_class(msgtype: str) -> Any:
    """Return the rclpy class of ``pkg/msg/Type``, or None if its package is not installed."""
    package, _, name = msgtype.partition('/msg/')
    try:
        return getattr(importlib.import_module(f'{package}.msg'), name)
    except (ImportError, AttributeError):
        return None


class BagReplayNode(Node):
    """Publishes a bag's messages at their recorded times (scaled by ``rate``)."""

    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        read_only = ParameterDescriptor(read_only=True)
        bag = self.declare_parameter('bag', '', read_only).value
        self.rate = float(self.declare_parameter('rate', 1.0, ParameterDescriptor(
            description='playback speed factor (> 0), settable while playing')).value)
        self.start_offset = float(self.declare_parameter('start_offset', 0.0, read_only).value)
        self.loop = bool(self.declare_parameter('loop', False, read_only).value)
        topics = list(self.declare_parameter('topics', Parameter.Type.STRING_ARRAY,
                                             read_only).value or [])
        self.publish_clock = bool(self.declare_parameter('publish_clock', True, read_only).value)
        self.wait_for_topics = list(self.declare_parameter(
            'wait_for_topics', Parameter.Type.STRING_ARRAY, read_only).value or [])
        self.wait_timeout = float(self.declare_parameter('wait_timeout', 30.0, read_only).value)
        self.exit_when_done = bool(self.declare_parameter('exit_when_done', True,
                                                          read_only).value)
        if not bag:
            raise ConfigError('<parameters>', 'bag', 'must name a bag or a dataset folder')
        if not self.rate > 0:
            raise ConfigError('<parameters>', 'rate', f'must be positive, got {self.rate}')
        self.bag_path = find_bag(Path(bag)) if is_dataset(bag) else Path(bag)
        with BagReader(self.bag_path) as reader:
            available = reader.topics
            self.bag_start_ns = reader.start_time_ns or 0
        unknown = sorted(set(topics) - set(available))
        if unknown:
            raise ConfigError('<parameters>', 'topics', f"{', '.join(unknown)} not in "
                              f"{self.bag_path}; it has {', '.join(sorted(available))}")
        self.topics = topics or sorted(available)
        self.published = 0
        self.skipped_types: set[str] = set()

        reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self._players = {}
        for topic in self.topics:
            msgtype = available[topic].msgtype
            kind = message_class(msgtype)
            if kind is None:
                self.skipped_types.add(msgtype)
                self.get_logger().warning(f'{topic}: no Python message class for {msgtype} '
                                          'here; not played')
                continue
            self._players[topic] = self.create_publisher(kind, topic, reliable)
        self._clock_out = (self.create_publisher(Clock, '/clock', 10) if self.publish_clock
                           else None)
        latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self._done = self.create_publisher(String, '~/done', latched)
        self.add_on_set_parameters_callback(self._validate)
        self.add_post_set_parameters_callback(self._apply)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._play, name='replay', daemon=True)
        self._thread.start()

    def destroy_node(self) -> None:
        """Stop playing, then destroy the node."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=5.0)
        super().destroy_node()

    def _validate(self, parameters: list[Parameter]) -> SetParametersResult:
        for parameter in parameters:
            if parameter.name == 'rate':
                value = parameter.value
                if not isinstance(value, (int, float)) or not value > 0:
                    return SetParametersResult(successful=False,
                                               reason=f'rate must be a number > 0, got {value}')
        return SetParametersResult(successful=True)

    def _apply(self, parameters: list[Parameter]) -> None:
        for parameter in parameters:
            if parameter.name == 'rate':
                self.rate = float(parameter.value)

    def _wait_for_subscribers(self) -> None:
        deadline = time.monotonic() + self.wait_timeout
        while not self._stop.is_set():
            waiting = [t for t in self.wait_for_topics if self.count_subscribers(t) == 0]
            if not waiting:
                return
            if time.monotonic() > deadline:
                self.get_logger().warning(f"no subscriber on {', '.join(waiting)} after "
                                          f'{self.wait_timeout:g} s; playing anyway')
                return
            time.sleep(SLEEP_SLICE_S)

    def _play(self) -> None:
        try:
            self._wait_for_subscribers()
            while not self._stop.is_set():
                self._play_once()
                if not self.loop:
                    break
            summary = (f'played {self.published} messages of {len(self._players)} topics '
                       f'from {self.bag_path}')
            self.get_logger().info(summary)
            self._done.publish(String(data=summary))
        except Exception as err:  # noqa: BLE001 - reported, then the process ends
            self.get_logger().error(f'replay stopped: {err}')
        if self.exit_when_done and not self._stop.is_set():
            self.context.try_shutdown()

    def _play_once(self) -> None:
        first_ns = self.bag_start_ns + round(self.start_offset * 1e9)
        wall_start = time.monotonic()
        bag_clock_ns = first_ns
        rate = self.rate
        with BagReader(self.bag_path) as reader:
            for item, data in reader.serialized_messages(list(self._players)):
                if item.timestamp_ns < first_ns:
                    continue
                if self.rate != rate:  # a live change: keep the current position, new speed
                    wall_start = time.monotonic()
                    first_ns, rate = bag_clock_ns, self.rate
                due = wall_start + (item.timestamp_ns - first_ns) / 1e9 / rate
                while not self._stop.is_set() and (left := due - time.monotonic()) > 0:
                    time.sleep(min(left, SLEEP_SLICE_S))
                if self._stop.is_set():
                    return
                bag_clock_ns = item.timestamp_ns
                if self._clock_out is not None:
                    clock = Clock()
                    clock.clock.sec, clock.clock.nanosec = divmod(item.timestamp_ns, 10**9)
                    self._clock_out.publish(clock)
                self._players[item.topic].publish(data)
                self.published += 1


def main(args: Sequence[str] | None = None) -> int:
    """Run the node until the bag is played (or Ctrl-C); exit status 1 on a bad parameter."""
    return run_node(BagReplayNode, NODE_NAME, args)
