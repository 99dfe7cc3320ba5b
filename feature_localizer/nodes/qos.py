"""Quality-of-service profiles that more than one node must agree on."""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

#: Messages a mocap stream may wait to be taken: 8 s at 120 Hz.
MOCAP_DEPTH = 1000

#: ``mav/pose_ground_truth``: reliable, and the last 30 s at 120 Hz (the evaluator's buffer)
#: kept for late joiners, so an evaluator whose subscription is matched after the flight has
#: started still gets the ground truth of its first frames (nodes of a graph start together and
#: discover each other in any order, seconds apart on a busy machine). Volatile subscribers (a
#: viewer wanting the latest pose) stay compatible.
GROUND_TRUTH_QOS = QoSProfile(depth=3600, reliability=ReliabilityPolicy.RELIABLE,
                              durability=DurabilityPolicy.TRANSIENT_LOCAL)


def mocap_input_qos(reliability: str) -> QoSProfile:
    """QoS of a mocap subscription: ``best_effort`` or ``reliable``, deep enough for bursts.

    Best effort matches every publisher (mocap drivers differ) but drops samples when the
    subscriber falls behind; reliable loses none, and matches only reliable publishers (such
    as bag_replay_node).
    """
    policy = (ReliabilityPolicy.RELIABLE if reliability == 'reliable'
              else ReliabilityPolicy.BEST_EFFORT)
    return QoSProfile(depth=MOCAP_DEPTH, reliability=policy)
