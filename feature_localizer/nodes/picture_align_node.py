"""Matches the MAV camera stream to the map image and draws the camera's footprint in it.

The thesis's picture_align: ``~/matches`` (map and frame side by side, match lines, the five
projected footprint points, counts and milliseconds), ``~/footprint`` (``PolygonStamped`` in map
pixels) and ``~/stats`` (`FrameStatistics`, one per processed frame); parameters and behaviour
as `feature_localizer.nodes.localization_node` describes.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from feature_localizer.nodes.localization_node import LocalizationNode
from feature_localizer.nodes.node_runner import run_node

NODE_NAME = 'picture_align_node'


class PictureAlignNode(LocalizationNode):
    """Aligns each frame with the map (no decomposition outputs)."""

    def __init__(self, **options: Any) -> None:
        super().__init__(NODE_NAME, **options)
        self._constructed = True


def main(args: Sequence[str] | None = None) -> int:
    """Run the node until Ctrl-C; exit status 1 on a missing map or a bad parameter."""
    return run_node(PictureAlignNode, NODE_NAME, args)
