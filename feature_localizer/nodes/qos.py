"""Quality-of-service profiles that more than one node must agree on."""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

#: ``mav/pose_ground_truth``: reliable, and the last 5 s at 120 Hz kept for late joiners, so an
#: evaluator whose subscription is matched after the flight has started still gets the ground
#: truth of its first frames (nodes of a graph start together and discover each other in any
#: order). Volatile subscribers (a viewer wanting the latest pose) stay compatible.
GROUND_TRUTH_QOS = QoSProfile(depth=600, reliability=ReliabilityPolicy.RELIABLE,
                              durability=DurabilityPolicy.TRANSIENT_LOCAL)
