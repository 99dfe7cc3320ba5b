"""bag_replay_node's `FramePacer`: frames out no faster than the graph reports them."""

from __future__ import annotations

import threading

import pytest

pytestmark = pytest.mark.ros  # the node module needs ROS 2


def test_a_frame_waits_until_a_report_covers_the_one_before_it():
    from feature_localizer.nodes.bag_replay_node import FramePacer

    pacer = FramePacer(ahead=2, timeout_s=60.0)
    stop = threading.Event()
    assert pacer.wait_turn(stop)  # nothing out: at once
    pacer.sent(100)
    assert pacer.wait_turn(stop)  # one out, two allowed
    pacer.sent(200)
    turns = []
    waiting = threading.Thread(target=lambda: turns.append(pacer.wait_turn(stop)))
    waiting.start()
    waiting.join(0.2)
    assert waiting.is_alive() and turns == []  # two out: the third waits
    pacer.reported(100)
    waiting.join(60)
    assert turns == [True] and pacer.given_up == 0


def test_a_report_of_a_later_frame_covers_one_the_node_dropped():
    from feature_localizer.nodes.bag_replay_node import FramePacer

    pacer = FramePacer(ahead=2, timeout_s=60.0)
    stop = threading.Event()
    for stamp in (100, 200):
        pacer.sent(stamp)
    pacer.reported(200)  # frame 100 never reported: 200's report covers it
    pacer.sent(300)
    pacer.sent(400)
    pacer.reported(300)
    assert pacer.wait_turn(stop) and pacer.given_up == 0


def test_a_frame_never_reported_is_given_up_on_after_the_timeout():
    from feature_localizer.nodes.bag_replay_node import FramePacer

    pacer = FramePacer(ahead=1, timeout_s=0.05)
    stop = threading.Event()
    pacer.sent(100)
    assert not pacer.wait_turn(stop)  # no report came: given up, the next may go
    assert pacer.given_up == 1
    assert pacer.wait_turn(stop)


def test_a_restart_forgets_the_frames_out_and_a_stop_ends_the_wait():
    from feature_localizer.nodes.bag_replay_node import FramePacer

    pacer = FramePacer(ahead=1, timeout_s=60.0)
    stop = threading.Event()
    pacer.sent(5_000)
    pacer.restart()  # the bag starts again, its stamps lower: nothing is out
    assert pacer.wait_turn(stop)
    pacer.sent(100)
    turns = []
    waiting = threading.Thread(target=lambda: turns.append(pacer.wait_turn(stop)))
    waiting.start()
    stop.set()
    waiting.join(60)
    assert not waiting.is_alive() and pacer.given_up == 0
