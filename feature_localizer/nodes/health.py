"""What a node tells ``/diagnostics`` about itself, and warns about in its log.

Every node keeps one `NodeHealth`: counters (frames in, out, ...), skips counted by kind with the
last reason, and the inputs it expects to hear from regularly. Once a second it publishes a
``diagnostic_msgs/DiagnosticArray`` on ``/diagnostics`` with one ``DiagnosticStatus`` (name and
hardware id: the node; level OK, or WARN while an expected input is silent or something was
skipped since the last report; the counters, and the process's resident memory, as key-value
pairs), as ``diagnostic_updater`` publishes it for C++ nodes, so ``rqt_runtime_monitor`` and the
diagnostic aggregator show it.

Skips are also logged, at most once per `WARN_PERIOD_S` for each kind; an input that falls silent
is logged once when it does, and once when it comes back.
"""

from __future__ import annotations

from dataclasses import dataclass
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node

from feature_localizer.resources import descendants_resident_mib, resident_mib

#: Seconds between two log warnings about skips of the same kind.
WARN_PERIOD_S = 5.0
#: Seconds between two reports on /diagnostics.
REPORT_PERIOD_S = 1.0
#: Key of the process's resident memory in each report.
RESIDENT_MEMORY = 'resident memory (MiB)'
#: ... and that of its child processes (a flight-mode localizer's re-anchoring process).
CHILDREN_RESIDENT_MEMORY = 'resident memory of child processes (MiB)'


@dataclass
class _Input:
    """An input the node expects at least every ``timeout_s`` once it has started."""

    description: str
    timeout_s: float
    last_seen: float
    silent: bool = False


class NodeHealth:
    """Counters, skips and silent inputs of one node, reported on ``/diagnostics``.

    Safe to call from any thread (worker threads count and skip, the executor reports).
    """

    def __init__(self, node: Node) -> None:
        self._node = node
        self._lock = threading.Lock()
        self._counts: dict[str, int] = {}
        self._skips: dict[str, int] = {}
        self._values: dict[str, str] = {}
        self._inputs: dict[str, _Input] = {}
        self._warned_at: dict[str, float] = {}
        self._skips_at_last_report = 0
        self.last_problem = ''
        self._publisher = node.create_publisher(DiagnosticArray, '/diagnostics', 10)
        node.create_timer(REPORT_PERIOD_S, self.report)

    # --- what the node tells ---------------------------------------------------------------

    def count(self, key: str, n: int = 1) -> None:
        """Add ``n`` to counter ``key`` (e.g. ``frames in``)."""
        with self._lock:
            self._counts[key] = self._counts.get(key, 0) + n

    def counter(self, key: str) -> int:
        """Return the value of counter ``key``."""
        with self._lock:
            return self._counts.get(key, 0)

    def skipped(self, kind: str) -> int:
        """Return how many skips of ``kind`` there were."""
        with self._lock:
            return self._skips.get(kind, 0)

    def skip(self, kind: str, detail: str) -> None:
        """Count a skipped input of ``kind`` (a short, fixed phrase) and warn, throttled."""
        now = time.monotonic()
        with self._lock:
            self._skips[kind] = count = self._skips.get(kind, 0) + 1
            self.last_problem = f'{kind}: {detail}'
            warn = now - self._warned_at.get(kind, -WARN_PERIOD_S) >= WARN_PERIOD_S
            if warn:
                self._warned_at[kind] = now
        if warn:
            self._node.get_logger().warning(f'skipped ({kind}): {detail} ({count} so far)')

    def show(self, key: str, value: object) -> None:
        """Report ``value`` under ``key`` (e.g. the algorithm in use)."""
        with self._lock:
            self._values[key] = str(value)

    def expect(self, name: str, timeout_s: float, description: str) -> None:
        """Expect input ``name`` at least every ``timeout_s`` from now on."""
        with self._lock:
            self._inputs[name] = _Input(description, timeout_s, time.monotonic())

    def heard(self, name: str) -> None:
        """Note that input ``name`` arrived."""
        with self._lock:
            entry = self._inputs.get(name)
            if entry is None:
                return
            entry.last_seen = time.monotonic()
            came_back = entry.silent
            entry.silent = False
        if came_back:
            self._node.get_logger().info(f'{entry.description} arrives again')

    # --- the report ------------------------------------------------------------------------

    def status(self) -> DiagnosticStatus:
        """Return the node's status now (level, message, key-value pairs)."""
        now = time.monotonic()
        newly_silent = []
        with self._lock:
            silent = []
            for entry in self._inputs.values():
                quiet = now - entry.last_seen
                if quiet > entry.timeout_s:
                    silent.append(f'no {entry.description} for {quiet:.0f} s')
                    if not entry.silent:
                        entry.silent = True
                        newly_silent.append(silent[-1])
            skips = sum(self._skips.values())
            recent_skips = skips - self._skips_at_last_report
            self._skips_at_last_report = skips
            values = [KeyValue(key=k, value=str(v)) for k, v in self._counts.items()]
            values += [KeyValue(key=f'skipped ({k})', value=str(v))
                       for k, v in self._skips.items()]
            values += [KeyValue(key=k, value=v) for k, v in self._values.items()]
            values.append(KeyValue(key='last problem', value=self.last_problem))
        values.append(KeyValue(key=RESIDENT_MEMORY, value=f'{resident_mib():.1f}'))
        children = descendants_resident_mib()
        if children > 0:
            values.append(KeyValue(key=CHILDREN_RESIDENT_MEMORY, value=f'{children:.1f}'))
        for message in newly_silent:
            self._node.get_logger().warning(message)
        problems = list(silent)
        if recent_skips:
            problems.append(f'{recent_skips} skipped since the last report')
        status = DiagnosticStatus()
        status.name = self._node.get_fully_qualified_name()
        status.hardware_id = self._node.get_name()
        status.level = DiagnosticStatus.WARN if problems else DiagnosticStatus.OK
        status.message = '; '.join(problems) or 'ok'
        status.values = values
        return status

    def report(self) -> None:
        """Publish the status on ``/diagnostics``."""
        array = DiagnosticArray()
        array.header.stamp = self._node.get_clock().now().to_msg()
        array.status = [self.status()]
        self._publisher.publish(array)
