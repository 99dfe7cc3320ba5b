"""A node's word that its inputs are connected, which the replay waits for.

DDS matches a publisher and a subscription on each side on its own, and on a busy machine the
two sides of one link may be seconds apart. A message sent before the subscription's side has
matched does not reach it (a best-effort frame is lost; a frame or a pose that comes seconds
late misses its partner). bag_replay_node sees its own publishers' side of each link, but not
whether, say, the undistortion node's output has reached the evaluator. So each node on the way
from the bag to the poses says when every one of its inputs has a matched publisher
(`rclpy.subscription.Subscription.get_publisher_count`): it publishes its fully qualified name
on `TOPIC` (transient local, so a replay that starts listening later still hears it), and again
every `REPEAT_PERIOD_S`: a reliable, transient-local sample published while the reader's side of
the link is still matching can be lost (seen here: the evaluator's word, published with the
replay's subscription matched on its side, never reached the replay, in one of 14 starts of the
composed evaluator graph; eProsima/Fast-DDS#3822 reports such losses), a repeat is not.
bag_replay_node's ``wait_for_nodes`` waits for those names (`AnnouncedNodes`).

This is about starting together; an input that loses its publisher later is the nodes'
``/diagnostics`` business (`health.NodeHealth.expect`).
"""

from __future__ import annotations

from collections.abc import Iterable

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.subscription import Subscription
from rclpy.timer import Timer
from std_msgs.msg import String

#: Where nodes announce that their inputs are matched (``std_msgs/String``: the node's name).
TOPIC = '/feature_localizer/inputs_matched'
#: Reliable and transient local: every announcing node keeps its one message for late joiners.
QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                 durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: How often a node looks at its inputs until they are all matched, seconds.
CHECK_PERIOD_S = 0.05
#: How often a node says it again once they are, seconds.
REPEAT_PERIOD_S = 1.0


class InputsMatched:
    """Announces ``node`` on `TOPIC` once each watched subscription has a matched publisher.

    Watch the inputs (`watch`) before the node is spun: the check runs on the node's executor.
    """

    def __init__(self, node: Node) -> None:
        self._node = node
        self._inputs: list[Subscription] = []
        self._out = node.create_publisher(String, TOPIC, QOS)
        self._announced = False
        self._timer: Timer = node.create_timer(CHECK_PERIOD_S, self._check)

    def watch(self, subscription: Subscription) -> Subscription:
        """Count ``subscription`` among the inputs; return it."""
        self._inputs.append(subscription)
        return subscription

    @property
    def announced(self) -> bool:
        """Whether the node has said its inputs are matched."""
        return self._announced

    def _check(self) -> None:
        if self._announced or not all(s.get_publisher_count() > 0 for s in self._inputs):
            return
        self._announce()
        self._announced = True
        self._node.destroy_timer(self._timer)
        self._timer = self._node.create_timer(REPEAT_PERIOD_S, self._announce)

    def _announce(self) -> None:
        self._out.publish(String(data=self._node.get_fully_qualified_name()))


class AnnouncedNodes:
    """The nodes heard on `TOPIC` (for a node that waits for them)."""

    def __init__(self, node: Node) -> None:
        self._names: set[str] = set()
        self._in = node.create_subscription(String, TOPIC, self._heard, QOS)

    def _heard(self, message: String) -> None:
        self._names.add(message.data)

    def missing(self, names: Iterable[str]) -> list[str]:
        """Those of ``names`` (fully qualified) not heard yet."""
        heard = set(self._names)  # a copy: the executor may add to it meanwhile
        return [name for name in names if name not in heard]
