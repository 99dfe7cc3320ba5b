"""A node process's Python threads: the interpreter lock changes hands every 0.5 ms, not 5.

A node runs Python on several threads: its executor's callbacks, its worker, and in flight mode
the re-anchoring detection. Only one runs Python at a time; a thread that comes back from
OpenCV (which lets go of the lock) waits for it until the one holding it lets go, which a
thread busy in Python does only when the interpreter asks it to, every `sys.getswitchinterval`
(5 ms by default). A tracked frame comes back from OpenCV a dozen times (warps, two
Lucas–Kanade passes, two homography fits, the pose's refinement), so beside a thread busy in
Python each of those waits could cost it up to 5 ms. Measured on this two-core machine with a
frame's tracking work (a warp, two Lucas–Kanade passes over 300 points and a homography fit)
beside a thread that only ran Python: 44–60 ms a frame at 5 ms (5–7 ms alone), 11–16 ms at
0.5 ms. The cost of asking more often is a few microseconds a switch, at most 2,000 a second.
"""

from __future__ import annotations

import sys

#: The interpreter's switch interval in a node process, seconds.
NODE_SWITCH_INTERVAL_S = 0.0005


def shorten_switch_interval(seconds: float = NODE_SWITCH_INTERVAL_S) -> None:
    """Make the interpreter ask a thread busy in Python to let go of its lock every ``seconds``."""
    sys.setswitchinterval(seconds)
