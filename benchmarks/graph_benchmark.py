"""The node graph against the core pipeline on the same bag: throughput and added latency.

    scripts/with_env python benchmarks/graph_benchmark.py [--seconds 30] [--algorithm ORB]
        [--scenario hover_rotate] [--mode frame] [--undistortion both] [--processes both]
        [--long-run 300]

- Offline: read the bag's frames, undistort, localize (the core `Localizer`, as the evaluator
  node runs it) in one process: frames per second.
- Graph: `feature-localizer launch evaluator` with the bag replayed at each of ``--rates``;
  poses out per second between the first and the last pose. The best of them over the offline
  rate is the cost of running as a graph (transport, message conversion, several processes
  on two cores); beyond its capacity the graph drops frames. ``--undistortion`` runs the graph
  with image_undistort_node (``node``), with the localizing node undistorting in-process
  (``in_process``, one process and one transfer of each frame fewer), or both in turn; and
  (``--processes``) with every node but the evaluator composed into one process (the
  launcher's default), with one process per node (``launch --separate``), or both.
- Graph, paced: replay as fast as the graph takes frames (``launch --paced``: bag_replay_node's
  ``pace_topic`` is the evaluator's ``~/stats``, two frames out at a time, every frame delivered
  reliably), so that nothing is dropped and the
  graph's throughput over the offline rate is what running as a graph costs. The offline rate
  it is set against is the mean of the offline runs just before and just after it (one more
  after each paced run): this machine's speed drifts by a third within minutes, and one
  offline run at the start put the paced runs of four alternating pairs at 0.58–0.91.
- Graph, not saturated (replay at ``--slow-rate``): per frame, the latency fields of
  ``~/stats`` (wall time from the replay publishing the frame: undistortion, delivery, queue,
  processing, and all of it to the pose), medians and 90th percentiles; and the latency less
  the localizer's own pipeline time (total_ms): what the graph adds.
- ``--long-run S``: the bag looped at 1× for S seconds (in-process undistortion): the frames
  replayed, the poses, and the evaluator's resident memory from its ``/diagnostics``, its
  own and with its child processes' (the re-anchoring process and its fork server): after the
  first minute, at the end, the largest, and the slope over the run after the first minute.
"""

from __future__ import annotations

import argparse
import itertools
import math
from pathlib import Path
import shutil
import signal
import statistics
import subprocess
import tempfile
import time

import rclpy
from rclpy.executors import SingleThreadedExecutor

from feature_localizer.core.flight import FlightLocalizer
from feature_localizer.core.localizer import Localizer
from feature_localizer.core.undistortion import Undistorter
from feature_localizer.graphs import graph_nodes
from feature_localizer.io.bag_reader import BagReader
from feature_localizer.io.dataset import load_dataset
from feature_localizer.io.image_messages import to_opencv
from feature_localizer.io.pose_messages import stamp_seconds
from feature_localizer.sim.flight_writer import write_flight
from feature_localizer.sim.scenario import load_scenario

EVALUATOR = 'extractor_descriptor_evaluator_node'


def offline(dataset: Path, algorithm: str, mode: str) -> tuple[float, int, float]:
    """Frames per second of read + undistort + localize, frames localized, median ms/frame.

    Flight mode as the node runs it, but re-anchoring in order, with no IMU or range.
    """
    folder = load_dataset(dataset)
    undistorter = Undistorter(folder.camera)
    localizer = Localizer(folder.map_view(), undistorter.output, algorithm)
    flight = FlightLocalizer(localizer) if mode == 'flight' else None
    started, frames, localized, totals = time.perf_counter(), 0, 0, []
    with BagReader(folder.bag) as bag:
        for item in bag.messages([folder.image_topic]):
            frame = undistorter.undistort_image(to_opencv(item.message))
            result = (localizer.localize(frame) if flight is None
                      else flight.localize(frame, stamp_seconds(item.message.header)).result)
            frames += 1
            localized += result.localized
            totals.append(result.timings_ms['total'])
    return frames / (time.perf_counter() - started), localized, statistics.median(totals)


def run_graph(dataset: Path, algorithm: str, mode: str, rate: float, latency: bool,
              in_process: bool, launch_options: tuple[str, ...] = (),
              seconds: float | None = None) -> dict[str, list]:
    """Run the evaluator graph once; wall-clock arrival times here, per stamp and topic.

    Only with ``latency`` are the statistics taken too (they cost this process CPU that the
    graph would otherwise have). ``launch_options`` go to ``launch`` too; with ``seconds`` the
    graph is stopped (Ctrl-C) after that long, and the frames replayed and the evaluator's
    resident memory are taken too.
    """
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PoseStamped

    from feature_localizer.msg import FrameStatistics, FrameTiming
    from feature_localizer.nodes import frame_timing
    from feature_localizer.nodes.health import CHILDREN_RESIDENT_MEMORY, RESIDENT_MEMORY
    from feature_localizer.nodes.readiness import InputsMatched

    rclpy.init()
    node = rclpy.create_node('graph_benchmark')
    seen: dict[str, list] = {'pose': [], 'stats': [], 'replayed': [], 'memory': []}

    def memory(array: DiagnosticArray) -> None:
        for status in array.status:
            if status.hardware_id == EVALUATOR:
                values = {v.key: float(v.value) for v in status.values
                          if v.key in (RESIDENT_MEMORY, CHILDREN_RESIDENT_MEMORY)}
                if RESIDENT_MEMORY in values:
                    seen['memory'].append((time.perf_counter(), values[RESIDENT_MEMORY],
                                           values.get(CHILDREN_RESIDENT_MEMORY, 0.0)))

    def replayed(timing: FrameTiming) -> None:
        if timing.stage == 'replay':
            seen['replayed'].append(frame_timing.nanoseconds(timing.header.stamp))

    of_evaluator = [node.create_subscription(
        PoseStamped, f'/{EVALUATOR}/pose', lambda m: seen['pose'].append(
            (frame_timing.nanoseconds(m.header.stamp), time.perf_counter())), 1000)]
    if latency:
        of_evaluator.append(node.create_subscription(
            FrameStatistics, f'/{EVALUATOR}/stats', seen['stats'].append, 1000))
    if seconds is not None:
        node.create_subscription(DiagnosticArray, '/diagnostics', memory, 100)
        node.create_subscription(FrameTiming, frame_timing.TOPIC, replayed, frame_timing.QOS)
    # the replay also waits until this node hears the evaluator: no pose of the first frames
    # is missed here
    matched = InputsMatched(node)
    for subscription in of_evaluator:
        matched.watch(subscription)
    graph = subprocess.Popen([
        shutil.which('feature-localizer') or 'feature-localizer', 'launch', 'evaluator',
        '--dataset', str(dataset), '--set', f'bag_replay_node:rate={rate}',
        '--set', f'{EVALUATOR}:algorithm={algorithm}', '--set', f'{EVALUATOR}:mode={mode}',
        '--set', 'bag_replay_node:wait_for_nodes='
                 f'{_nodes_to_wait_for(dataset, in_process, node.get_fully_qualified_name())}',
        *launch_options,
        *([] if in_process else ['--undistort-node'])],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    stop_at = None if seconds is None else time.monotonic() + seconds
    while graph.poll() is None:
        executor.spin_once(timeout_sec=0.05)
        if stop_at is not None and time.monotonic() > stop_at:
            graph.send_signal(signal.SIGINT)
            stop_at = None
    node.destroy_node()
    rclpy.shutdown()
    return seen


def _nodes_to_wait_for(dataset: Path, in_process: bool, also: str) -> list[str]:
    """Return the nodes the evaluator graph's replay waits for (`graphs`), and ``also``."""
    replay = next(spec for spec in graph_nodes('evaluator', dataset, in_process)
                  if spec.executable == 'bag_replay_node')
    return [*replay.parameters['wait_for_nodes'], also]


def _per_loop(stamps: list[int]) -> list[int]:
    """Lengths of the runs of rising stamps: items per loop of a looped bag."""
    runs = [1] if stamps else []
    for before, stamp in itertools.pairwise(stamps):
        if stamp < before:
            runs.append(0)
        runs[-1] += 1
    return runs


def _slope_per_minute(samples: list[tuple[float, float]]) -> float:
    """Least-squares slope of (seconds, MiB) samples, MiB per minute (NaN for too few)."""
    if len(samples) < 3:
        return math.nan
    return statistics.linear_regression([t for t, _ in samples],
                                        [m for _, m in samples]).slope * 60.0


def _median_p90(values: list[float]) -> str:
    """Median and 90th percentile of the finite values, and how many there were."""
    finite = [v for v in values if math.isfinite(v)]
    if len(finite) < 2:
        return 'n/a'
    return (f'{statistics.median(finite):.1f} / {statistics.quantiles(finite, n=10)[-1]:.1f} '
            f'({len(finite)} frames)')


def main() -> None:
    """Print the comparison."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seconds', type=float, default=30.0)
    parser.add_argument('--algorithm', default='ORB')
    parser.add_argument('--scenario', default='hover_rotate',
                        help="a scenario's name (bags/NAME.yaml) or a manifest's path")
    parser.add_argument('--mode', choices=('frame', 'flight'), default='frame')
    parser.add_argument('--undistortion', choices=('node', 'in_process', 'both'),
                        default='both')
    parser.add_argument('--processes', choices=('separate', 'composed', 'both'),
                        default='both', help='one process per node (launch --separate), every '
                                             "node but the evaluator in one (the launcher's "
                                             'default), or both')
    parser.add_argument('--rates', type=float, nargs='+', default=[1.0, 1.25, 1.5, 2.0, 3.0],
                        help='replay rates to measure the graph at')
    parser.add_argument('--slow-rate', type=float, default=0.5)
    parser.add_argument('--long-run', type=float, default=None, metavar='SECONDS',
                        help='instead: loop the bag at 1x this long; poses and memory')
    args = parser.parse_args()
    if args.long_run is not None:
        long_run(args)
        return
    in_process = {'node': [False], 'in_process': [True], 'both': [False, True]}
    composed = {'separate': [False], 'composed': [True], 'both': [False, True]}
    variants = list(itertools.product(in_process[args.undistortion], composed[args.processes]))
    rows: list[tuple[str, str]] = []
    with tempfile.TemporaryDirectory() as scratch:
        scenario = load_scenario(args.scenario, duration_s=args.seconds)
        dataset = Path(scratch) / scenario.name  # a manifest's path too, not only a name
        write_flight(scenario, dataset)
        camera_hz = scenario.camera_rate_hz
        offline_fps, localized, offline_ms = offline(dataset, args.algorithm, args.mode)
        rows.append(('offline read + undistort + localize (frames/s)', f'{offline_fps:.1f}'))
        rows.append(('localizer time per frame offline, median (ms)', f'{offline_ms:.1f}'))
        before_fps = offline_fps  # the offline run before the next paced one
        for in_process, composed in variants:
            how = 'undistorting in-process' if in_process else 'with image_undistort_node'
            how += ', composed' if composed else ', one process per node'
            composing = () if composed else ('--separate',)
            graph_fps = {}
            for rate in args.rates:
                poses = run_graph(dataset, args.algorithm, args.mode, rate, False,
                                  in_process, composing)['pose']
                graph_fps[rate] = (len(poses) - 1) / (poses[-1][1] - poses[0][1])
                rows.append((f'graph {how}, replay at {rate:g}× = {camera_hz * rate:g} '
                             'frames/s in (poses/s)', f'{graph_fps[rate]:.1f}'))
            rows.append((f'graph {how} at its best / offline',
                         f'{max(graph_fps.values()) / offline_fps:.2f}'))
            paced = run_graph(dataset, args.algorithm, args.mode, 1.0, False, in_process,
                              ('--paced', *composing))['pose']
            paced_fps = (len(paced) - 1) / (paced[-1][1] - paced[0][1])
            after_fps = offline(dataset, args.algorithm, args.mode)[0]
            rows.append((f'graph {how}, replay paced by the graph (poses/s; poses)',
                         f'{paced_fps:.1f}; {len(paced)}'))
            rows.append((f'graph {how}, paced: offline frames/s just before and after',
                         f'{before_fps:.1f}, {after_fps:.1f}'))
            rows.append((f'graph {how}, paced / offline (their mean)',
                         f'{paced_fps / ((before_fps + after_fps) / 2):.2f}'))
            before_fps = after_fps
            stats = [m for m in run_graph(dataset, args.algorithm, args.mode, args.slow_rate,
                                          True, in_process, composing)['stats']
                     if math.isfinite(m.latency_ms)]
            poses = sum(m.localized for m in stats)
            rows.append((f'graph {how} at {args.slow_rate:g}×: poses / frames timed',
                         f'{poses} / {len(stats)}'))
            for name in ('undistort_ms', 'delivery_ms', 'queue_ms', 'processing_ms',
                         'total_ms', 'latency_ms'):
                values = [getattr(m, name) for m in stats]
                rows.append((f'graph {how} at {args.slow_rate:g}×: {name}, median / 90th '
                             'percentile', f'{_median_p90(values)}'))
            rows.append((f'graph {how} at {args.slow_rate:g}×: latency less the pipeline, '
                         'median / 90th percentile (ms)',
                         _median_p90([m.latency_ms - m.total_ms for m in stats])))
    print(f'{args.algorithm}, {args.mode} mode, {args.seconds:g} s {args.scenario} bag, '
          f'{localized} frames localized offline')
    print('| measure | value |')
    print('| --- | ---: |')
    for name, value in rows:
        print(f'| {name} | {value} |')


def long_run(args: argparse.Namespace) -> None:
    """Loop the bag at 1× for ``args.long_run`` seconds: poses, frames, resident memory."""
    with tempfile.TemporaryDirectory() as scratch:
        scenario = load_scenario(args.scenario, duration_s=args.seconds)
        dataset = Path(scratch) / scenario.name
        write_flight(scenario, dataset)
        seen = run_graph(dataset, args.algorithm, args.mode, 1.0, False, True,
                         ('--set', 'bag_replay_node:loop=true'), args.long_run)
    replayed, poses = seen['replayed'], seen['pose']
    print(f'{args.algorithm}, {args.mode} mode, {args.seconds:g} s {args.scenario} bag looped '
          f'at 1× for {args.long_run:g} s, undistorting in-process')
    print('| measure | value |')
    print('| --- | ---: |')
    rows = [('frames replayed', f'{len(replayed)}'),
            ('poses', f'{len(poses)} ({len(poses) / max(len(replayed), 1):.1%})'),
            ('poses per loop of the bag, in order',
             ', '.join(str(n) for n in _per_loop([stamp for stamp, _ in poses])))]
    own = [(t, mib) for t, mib, _ in seen['memory']]
    with_children = [(t, mib + children) for t, mib, children in seen['memory']]
    for whose, memory in (('evaluator', own),
                          ('evaluator and its re-anchoring process', with_children)):
        rows += _memory_rows(whose, memory)
    for name, value in rows:
        print(f'| {name} | {value} |')


def _memory_rows(whose: str, memory: list[tuple[float, float]]) -> list[tuple[str, str]]:
    """Return the long run's memory rows: after 1 min, at the end, the largest; the slopes."""
    if not memory:
        return [(f'{whose}: resident memory', 'n/a')]
    start = memory[0][0]
    settled = [(t - start, mib) for t, mib in memory if t - start >= 60.0]
    if not settled:
        return [(f'{whose}: resident memory', 'n/a (under a minute)')]
    late = [(t, mib) for t, mib in settled if t >= (settled[0][0] + settled[-1][0]) / 2.0]
    return [(f'{whose}: resident memory after 1 min / at the end / largest (MiB)',
             f'{settled[0][1]:.1f} / {memory[-1][1]:.1f} / {max(m for _, m in memory):.1f}'),
            (f'{whose}: its slope after the first minute; over the last half of that (MiB/min)',
             f'{_slope_per_minute(settled):.2f}; {_slope_per_minute(late):.2f}')]


if __name__ == '__main__':
    main()
