"""Load test: the evaluator graph replaying 2 100 frames at five times the recorded rate.

The graph must keep up or drop frames, no node may die, and every node's resident memory after
2 000 frames (counted by the bag time the replay publishes on /clock) must be within 10 % of
what it was once warmed up: frames are never queued without bound. "Warmed up" is a condition,
not a moment: 300 frames played and 50 localized by the evaluator (its map features, matcher
and buffers built). A fresh-clone run on a busy machine once took its first sample after 200
frames played but before the evaluator had processed many, and saw 103.8 → 121.3 MB; sampled
every two seconds through a whole run, the evaluator is at 116 MB after 2 s and stays at
120 MB from 12 s on, so that was warm-up, not a leak.
"""

from __future__ import annotations

from pathlib import Path
import shutil

from conftest import child_pids
import pytest

from feature_localizer.sim.scenario import load_scenario

pytestmark = pytest.mark.ros  # needs ROS 2 and the colcon build

EVALUATOR = 'extractor_descriptor_evaluator_node'


@pytest.fixture(scope='module')
def long_dataset(rendered_flight) -> Path:
    """105 s of hover_rotate at 20 Hz: 2 101 frames (about 760 MB of mono8 images)."""
    return rendered_flight('hover_rotate', 105.0)


def resident_kib(pid: int) -> int:
    for line in Path(f'/proc/{pid}/status').read_text().splitlines():
        if line.startswith('VmRSS:'):
            return int(line.split()[1])
    raise AssertionError(f'no VmRSS for {pid}')


def process_name(pid: int) -> str:
    """The node executable a process runs, or ``node_container``."""
    arguments = Path(f'/proc/{pid}/cmdline').read_bytes().split(b'\0')
    return next((Path(a.decode()).name for a in arguments
                 if a.endswith((b'_node', b'/node_container'))), arguments[0].decode())


def test_replay_at_five_times_the_rate_keeps_memory_flat_and_every_node_alive(
        long_dataset, ros_context, spin_until, start_process):
    import rclpy
    from rosgraph_msgs.msg import Clock

    from feature_localizer.msg import FrameStatistics

    node = rclpy.create_node('load_test', context=ros_context)
    stats: list[FrameStatistics] = []
    node.create_subscription(FrameStatistics, f'/{EVALUATOR}/stats', stats.append, 100)
    clock: list[float] = []
    node.create_subscription(Clock, '/clock', lambda m: clock.append(
        m.clock.sec + m.clock.nanosec * 1e-9), 100)
    start_s = load_scenario('hover_rotate').start_time_s
    command = shutil.which('feature-localizer')
    assert command is not None
    graph = start_process(command, 'launch', 'evaluator', '--dataset', long_dataset,
                          '--set', 'bag_replay_node:rate=5.0', '--linger', '3')

    def frames_played() -> int:
        """Frames the replay has published: bag time since the start, at 20 Hz."""
        return int((clock[-1] - start_s) * 20) if clock else 0

    assert spin_until([node], lambda: frames_played() >= 300 and stats
                      and stats[-1].frames_processed >= 50, 120), graph.log()
    nodes = {process_name(pid): pid for pid in child_pids(graph.process.pid)}
    # the evaluator (undistorting the frames itself), and the container of the replay, the
    # mocap transform and the visualisation
    assert set(nodes) == {EVALUATOR, 'node_container'}, nodes
    early = {name: resident_kib(pid) for name, pid in nodes.items()}
    processed_early = stats[-1].frames_processed
    assert spin_until([node], lambda: frames_played() >= 2000, 120), graph.log()
    late = {name: resident_kib(pid) for name, pid in nodes.items()}  # all still alive
    assert spin_until([node], lambda: graph.process.poll() is not None, 60), graph.log()
    node.destroy_node()

    assert graph.wait() == 0, graph.log()  # the graph ended because the bag was played
    assert 'exited with status' not in graph.output()[1]
    for name, kib in late.items():
        assert kib <= 1.10 * early[name], (name, early[name], kib)
    last = stats[-1]
    assert last.frames_processed > processed_early  # it kept localizing, on a busy machine too
    print(f'played {frames_played()} frames; the evaluator processed {last.frames_processed}, '
          f'dropped {last.frames_dropped} from its mailbox; resident KiB warmed up / after 2000 '
          f'frames: {early} / {late}')
