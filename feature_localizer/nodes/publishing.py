"""Publishing only what someone hears: a message nobody subscribes to is not even built.

rclpy converts each message to its C form and serializes it in the caller's thread, with the
GIL held: in the evaluator's worker, the eight messages of a localized frame (pose, its
covariance for camera and body, two odometries, the decomposition, the footprint, the error)
took a tenth of its time in a paced graph (sampled with py-spy, survey_30hz, ORB flight mode)
where only the pose and the statistics had subscribers. With volatile durability, which all of
these have, DDS delivers a message to the readers matched when it is written and to no later
one, so a message written to no matched reader reaches no one: skipping it changes nothing a
subscriber sees.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from rclpy.publisher import Publisher


def publish_if_heard(publisher: Publisher, build: Callable[..., Any], *args: Any) -> bool:
    """Publish ``build(*args)`` if ``publisher`` has a matched subscription; whether it did."""
    if publisher.get_subscription_count() == 0:
        return False
    publisher.publish(build(*args))
    return True
