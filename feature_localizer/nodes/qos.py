"""Quality-of-service profiles that more than one node must agree on."""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, qos_profile_sensor_data, QoSProfile, ReliabilityPolicy

from feature_localizer.nodes.parameters import one_of, ParameterSpec

#: Values of a subscription's reliability parameter (`reliability_parameter`).
RELIABILITIES = ('best_effort', 'reliable')

#: Messages a mocap stream may wait to be taken: 8 s at 120 Hz.
MOCAP_DEPTH = 1000

#: ``mav/pose_ground_truth``: reliable, and the last 30 s at 120 Hz (the evaluator's buffer)
#: kept for late joiners, so an evaluator whose subscription is matched after the flight has
#: started still gets the ground truth of its first frames (nodes of a graph start together and
#: discover each other in any order, seconds apart on a busy machine). Volatile subscribers (a
#: viewer wanting the latest pose) stay compatible.
GROUND_TRUTH_QOS = QoSProfile(depth=3600, reliability=ReliabilityPolicy.RELIABLE,
                              durability=DurabilityPolicy.TRANSIENT_LOCAL)


def reliability_parameter(name: str, what: str, when_reliable: str) -> ParameterSpec:
    """Return the read-only parameter choosing the reliability of the ``what`` subscription."""
    return ParameterSpec(name, 'best_effort', f'QoS reliability of the {what} subscription: '
                         'best_effort (matches every publisher, may drop messages when busy) or '
                         f'reliable ({when_reliable}; needs a reliable publisher)',
                         read_only=True, check=one_of(RELIABILITIES))


def _policy(reliability: str) -> ReliabilityPolicy:
    return (ReliabilityPolicy.RELIABLE if reliability == 'reliable'
            else ReliabilityPolicy.BEST_EFFORT)


def image_input_qos(reliability: str) -> QoSProfile:
    """QoS of a frame subscription: the sensor-data profile, or the same made ``reliable``.

    Best effort is what a camera driver offers and a frame a busy node can lose; reliable
    delivers each frame sent once the publisher has matched (also one sent while the
    subscriber was still discovering it), which a replay paced by the node's reports
    (bag_replay_node ``pace_topic``) needs to give it every frame.
    """
    sensor = qos_profile_sensor_data
    return QoSProfile(history=sensor.history, depth=sensor.depth,
                      durability=sensor.durability, reliability=_policy(reliability))


def mocap_input_qos(reliability: str) -> QoSProfile:
    """QoS of a mocap subscription: ``best_effort`` or ``reliable``, deep enough for bursts.

    Best effort matches every publisher (mocap drivers differ) but drops samples when the
    subscriber falls behind; reliable loses none, and matches only reliable publishers (such
    as bag_replay_node).
    """
    return QoSProfile(depth=MOCAP_DEPTH, reliability=_policy(reliability))
