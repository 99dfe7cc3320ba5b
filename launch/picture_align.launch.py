"""Start the thesis's picture_align graph on a dataset folder (full ROS 2 installs).

``ros2 launch feature_localizer picture_align.launch.py dataset:=/path/to/dataset``.
Where ``ros2 launch`` is missing, ``feature-localizer launch picture_align --dataset DIR`` starts
the same graph, with the same parameter file, as processes.
"""

import os
import sys

sys.path.insert(0, os.path.dirname(__file__))

from graph_launch import graph_launch_description  # noqa: E402


def generate_launch_description():
    """Return the launch description of the picture_align graph."""
    return graph_launch_description('picture_align')
