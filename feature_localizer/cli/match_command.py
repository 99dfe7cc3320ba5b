"""``feature-localizer match``: match two images and estimate the homography A -> B."""

from __future__ import annotations

import argparse

from feature_localizer.cli.common import (
    add_algorithm_options,
    algorithm_params,
    number,
    output_file,
    output_image,
    positive,
    read_image,
    write_image,
)
from feature_localizer.core.drawing import draw_matches, draw_text
from feature_localizer.core.features import create_feature_algorithm
from feature_localizer.core.footprint import apply_homography, frame_corners
from feature_localizer.core.homography import ESTIMATORS, HomographyConfig
from feature_localizer.core.localizer import match_and_fit, StageTimer
from feature_localizer.core.matching import DescriptorMatcher, MatcherConfig, METHODS
from feature_localizer.io.json_file import write_json


def add_parser(subcommands: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register the subcommand."""
    parser = subcommands.add_parser(
        'match', help='match two images and estimate the homography A -> B',
        description='Prints per-stage counts and times and the homography from A to B.')
    parser.add_argument('image_a', help='first image (the "frame")')
    parser.add_argument('image_b', help='second image (the "map")')
    add_algorithm_options(parser)
    parser.add_argument('--ratio', type=number(0.0, 1.0, open_low=True), default=0.75,
                        help="Lowe's ratio, in (0, 1] (0.75)")
    parser.add_argument('--mutual', action='store_true', help='keep mutual best matches only')
    parser.add_argument('--matcher', choices=METHODS, default='bruteforce')
    parser.add_argument('--estimator', choices=list(ESTIMATORS), default='MAGSAC')
    parser.add_argument('--threshold', type=positive, default=3.0,
                        help='inlier reprojection threshold, px (3)')
    parser.add_argument('--json', type=output_file, metavar='OUT',
                        help='write counts, times and H as JSON')
    parser.add_argument('--draw', type=output_image, metavar='OUT.png',
                        help='draw the matches (inliers green) and the outline of A in B')
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Run the subcommand; returns the exit status (1 when no homography was found)."""
    image_a, image_b = read_image(args.image_a), read_image(args.image_b)
    algorithm = create_feature_algorithm(args.algorithm, **algorithm_params(args.param))
    matcher = DescriptorMatcher(algorithm.norm, MatcherConfig(args.ratio, args.mutual,
                                                              args.matcher))
    config = HomographyConfig(args.estimator, args.threshold)
    size_a, size_b = (image_a.shape[1], image_a.shape[0]), (image_b.shape[1], image_b.shape[0])
    timer = StageTimer()
    features_a = algorithm.detect_and_compute(image_a)
    features_b = algorithm.detect_and_compute(image_b)
    timer.lap('detect')
    matcher.set_map(features_b.descriptors)  # the index is built in the match stage
    found = match_and_fit(features_a, features_b, matcher, size_a, size_b, config, timer)
    xy_a, xy_b, estimate, timings = found.frame_xy, found.map_xy, found.estimate, timer.ms
    ratio = estimate.inliers / len(xy_a) if len(xy_a) else 0.0
    print(f'{algorithm.name}: features A {len(features_a)}, B {len(features_b)}; '
          f'ratio-test matches {len(xy_a)}; inliers {estimate.inliers} ({ratio:.0%})')
    print('ms: ' + ', '.join(f'{stage} {ms:.1f}' for stage, ms in timings.items()))
    if estimate.H is None:
        print(f'no homography: {estimate.failure}')
    else:
        print('H (A -> B):')
        for row in estimate.H:
            print('  ' + '  '.join(f'{v: .6g}' for v in row))
    if args.json:
        write_json(args.json, {
            'algorithm': algorithm.name, 'image_a': args.image_a, 'image_b': args.image_b,
            'H': None if estimate.H is None else estimate.H.tolist(),
            'features_a': len(features_a), 'features_b': len(features_b),
            'matches_ratio': len(xy_a), 'inliers': estimate.inliers, 'inlier_ratio': ratio,
            'timings_ms': timings, 'failure': estimate.failure})
    if args.draw:
        outline = None if estimate.H is None else apply_homography(estimate.H,
                                                                   frame_corners(*size_a))
        canvas = draw_matches(image_a, image_b, xy_a, xy_b, estimate.inlier_mask, outline)
        draw_text(canvas, [f'{algorithm.name}: {len(xy_a)} matches, {estimate.inliers} '
                           f'inliers', estimate.failure or 'outline of A in B in yellow'])
        write_image(args.draw, canvas)
    return 0 if estimate.H is not None else 1
