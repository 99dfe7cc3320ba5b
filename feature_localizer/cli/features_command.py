"""``feature-localizer features``: detect and describe the keypoints of one image."""

from __future__ import annotations

import argparse
import time

import numpy as np

from feature_localizer.cli.common import (
    add_algorithm_options,
    algorithm_params,
    at_least_one,
    output_file,
    output_image,
    read_image,
    write_image,
)
from feature_localizer.core.drawing import draw_keypoints
from feature_localizer.core.features import create_feature_algorithm
from feature_localizer.io.json_file import write_json


def add_parser(subcommands: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register the subcommand."""
    parser = subcommands.add_parser(
        'features', help='detect and describe the keypoints of an image',
        description='Prints the keypoint count and the detect+describe time of an algorithm.')
    parser.add_argument('image', help='image file')
    add_algorithm_options(parser)
    parser.add_argument('--repeat', type=at_least_one, default=1, metavar='N',
                        help='run N times and report the median time (default 1)')
    parser.add_argument('--json', type=output_file, metavar='OUT',
                        help='write the keypoints as JSON')
    parser.add_argument('--draw', type=output_image, metavar='OUT.png',
                        help='draw the keypoints')
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Run the subcommand; returns the exit status."""
    image = read_image(args.image)
    algorithm = create_feature_algorithm(args.algorithm, **algorithm_params(args.param))
    times = []
    for _ in range(args.repeat):
        start = time.perf_counter()
        features = algorithm.detect_and_compute(image)
        times.append((time.perf_counter() - start) * 1e3)
    milliseconds = float(np.median(times))
    print(f'{algorithm.name}: {len(features)} keypoints in {milliseconds:.1f} ms '
          f'({image.shape[1]}×{image.shape[0]}, descriptor {features.descriptors.shape[1]} '
          f"{'bytes' if algorithm.binary else 'floats'})")
    if args.json:
        write_json(args.json, {
            'algorithm': algorithm.name, 'image': args.image, 'params': algorithm.params,
            'width': image.shape[1], 'height': image.shape[0], 'count': len(features),
            'ms': milliseconds,
            'keypoints': [{'x': kp.pt[0], 'y': kp.pt[1], 'size': kp.size, 'angle': kp.angle,
                           'response': kp.response} for kp in features.keypoints]})
    if args.draw:
        write_image(args.draw, draw_keypoints(image, features))
    return 0
