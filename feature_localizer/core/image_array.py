"""The core's image type: a numpy array (H×W or H×W×C) of any integer or floating dtype.

Named apart from ``sensor_msgs.msg.Image``, the message type the nodes convert from.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

ImageArray = NDArray[np.integer[Any] | np.floating[Any]]
