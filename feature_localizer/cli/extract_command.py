"""``feature-localizer extract``: one frame of a bag as PNG, with its ground-truth pose."""

from __future__ import annotations

import argparse
from pathlib import Path
import sys

import yaml

from feature_localizer.cli.common import (
    CommandError,
    non_negative,
    number,
    output_image,
    write_image,
)
from feature_localizer.io.bag_reader import BagMessage, BagReader, IMAGE_TYPES
from feature_localizer.io.dataset import is_dataset, load_dataset
from feature_localizer.io.image_messages import to_opencv
from feature_localizer.io.pose_messages import stamp_seconds


def add_parser(subcommands: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register the subcommand."""
    parser = subcommands.add_parser(
        'extract', help='write one frame of a bag as PNG (and its ground-truth pose)',
        description='Writes the image at a sequence index or time of a bag (ROS 1, ROS 2 '
                    'sqlite3 or MCAP; Image or CompressedImage) as PNG in its original colours. '
                    'Given a dataset folder, also prints the ground-truth camera pose '
                    'interpolated at the frame stamp, as yaml.')
    parser.add_argument('source', metavar='BAG_OR_DATASET')
    parser.add_argument('--topic', help="image topic (default: the dataset's, or the bag's "
                                        'only image topic)')
    which = parser.add_mutually_exclusive_group(required=True)
    which.add_argument('--index', type=number(0, integer=True), metavar='N',
                       help='0-based index on the topic')
    which.add_argument('--time', type=non_negative, metavar='SECONDS',
                       help="seconds from the bag's first message; the nearest frame is taken")
    parser.add_argument('--out', required=True, type=output_image, metavar='FRAME.png')
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Run the subcommand; returns the exit status."""
    dataset = load_dataset(args.source) if is_dataset(args.source) else None
    bag_path = dataset.bag if dataset else Path(args.source)
    with BagReader(bag_path) as bag:
        topic = args.topic or (dataset.image_topic if dataset else _only_image_topic(bag))
        info = bag.topics.get(topic)
        if info is None or info.msgtype not in IMAGE_TYPES:
            raise CommandError(f'{bag_path}: no image topic {topic}; image topics: '
                               f'{", ".join(bag.image_topics) or "none"}')
        index, item = _select(bag, topic, args.index, args.time)
    write_image(args.out, to_opencv(item.message))
    report = {'topic': topic, 'index': index, 'stamp': stamp_seconds(item.message.header),
              'bag_time_ns': item.timestamp_ns}
    if dataset is not None:
        truth = dataset.ground_truth().track.interpolate(stamp_seconds(item.message.header))
        report['ground_truth'] = None if truth is None else {
            'frame': 'world (camera optical frame pose, T_world_cam)',
            'position': [float(v) for v in truth.t],
            'orientation': [float(v) for v in truth.quat_xyzw]}
    yaml.safe_dump(report, sys.stdout, sort_keys=False, default_flow_style=None)
    return 0


def _select(bag: BagReader, topic: str, index: int | None,
            seconds: float | None) -> tuple[int, BagMessage]:
    count = bag.topics[topic].count
    if index is not None:
        if not 0 <= index < count:
            raise CommandError(f'--index {index} is outside 0..{count - 1} of {topic}')
        for i, item in enumerate(bag.messages([topic])):
            if i == index:
                return i, item
        raise CommandError(f'{topic} ended before index {index}')
    assert seconds is not None and bag.start_time_ns is not None
    duration_s = ((bag.end_time_ns or bag.start_time_ns) - bag.start_time_ns) * 1e-9
    if seconds > duration_s:
        raise CommandError(f'--time {seconds:g} is after the end of the bag ({duration_s:.3f} s)')
    target = bag.start_time_ns + round(seconds * 1e9)
    best: tuple[int, BagMessage] | None = None
    for i, item in enumerate(bag.messages([topic])):
        if best is None or abs(item.timestamp_ns - target) < abs(best[1].timestamp_ns - target):
            best = (i, item)
        elif item.timestamp_ns > target:
            break
    if best is None:
        raise CommandError(f'{topic} holds no message')
    return best


def _only_image_topic(bag: BagReader) -> str:
    topics = bag.image_topics
    if len(topics) != 1:
        raise CommandError(f'{bag.path}: holds {len(topics)} image topics '
                           f'({", ".join(topics) or "none"}); choose one with --topic')
    return topics[0]
