"""``feature-localizer mpp``: ground resolution against height, and the orbital-match height."""

from __future__ import annotations

import argparse
import math

from feature_localizer.cli.common import at_least_one, CommandError, output_figure, positive
from feature_localizer.core.calibration_files import load_camera
from feature_localizer.core.meters_per_pixel import HIRISE_MPP, NadirCamera

#: Pixel pitch assumed when no sensor size is given (only the angle of view depends on it).
DEFAULT_PIXEL_PITCH_M = 6e-6


def add_parser(subcommands: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register the subcommand."""
    parser = subcommands.add_parser(
        'mpp', help='meters per pixel against height (thesis formulas 5.1-5.3)',
        description='Prints the ground size of a pixel at several heights and the height at '
                    'which the camera matches an orbital resolution (HiRISE: 0.3 m/px).')
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument('--camchain', metavar='YAML',
                        help='Kalibr camchain or camera_info yaml to take the camera from')
    source.add_argument('--focal', type=positive, metavar='PX', help='focal length in pixels')
    parser.add_argument('--camera', default='cam0', help='camchain entry (default cam0)')
    parser.add_argument('--resolution', type=at_least_one, metavar='PX',
                        help='pixels along the axis (with --focal)')
    parser.add_argument('--sensor-size', type=positive, metavar='M',
                        help='sensor size along the axis in metres (for the angle of view)')
    parser.add_argument('--heights', type=positive, nargs='+', metavar='M',
                        default=[0.5, 1, 2, 5, 10, 20, 50, 100, 200])
    parser.add_argument('--orbital-mpp', type=positive, default=HIRISE_MPP, metavar='M',
                        help='orbital image resolution to match (default 0.3, HiRISE)')
    parser.add_argument('--plot', type=output_figure, metavar='OUT.png',
                        help="meters per pixel against height with the orbital resolution's "
                             "height marked (the thesis's Fig. 5.4)")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Run the subcommand; returns the exit status."""
    if args.camchain:
        model = load_camera(args.camchain, args.camera)
        focal, resolution = float(model.K[0, 0]), model.width
    else:
        if args.resolution is None:
            raise CommandError('--focal needs --resolution')
        focal, resolution = args.focal, args.resolution
    if focal <= 0 or resolution <= 0:
        raise CommandError('focal length and resolution must be positive')
    sensor = args.sensor_size or resolution * DEFAULT_PIXEL_PITCH_M
    camera = NadirCamera(focal, resolution, sensor)
    print(f'focal {focal:g} px, {resolution} px across, angle of view '
          f'{math.degrees(camera.angle_of_view_rad):.1f}°: MPP = {1 / focal:.5f} · h')
    print(f"{'height m':>10}  {'m/px':>10}")
    for height in args.heights:
        print(f'{height:>10g}  {camera.meters_per_pixel(height):>10.5f}')
    match = camera.height_for(args.orbital_mpp)
    print(f'{args.orbital_mpp:g} m/px is reached at {match:.1f} m')
    if args.plot:
        from feature_localizer.evaluation.plots import write_mpp_figure

        top = max(max(args.heights), 1.2 * match)
        print(f'plot: {write_mpp_figure(args.plot, camera, top, args.orbital_mpp)}')
    return 0
