"""``feature-localizer synth``: render a scenario into a dataset folder."""

from __future__ import annotations

import argparse
from pathlib import Path

from feature_localizer.cli.common import CommandError, output_folder, positive, progress_bar
from feature_localizer.io.bag_writer import BAG_FORMATS
from feature_localizer.io.dataset import is_dataset
from feature_localizer.sim.flight_writer import remove_bag, write_flight
from feature_localizer.sim.scenario import load_scenario, scenario_names


def add_parser(subcommands: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register the subcommand."""
    names = ', '.join(scenario_names()) or 'none found'
    parser = subcommands.add_parser(
        'synth', help='render a synthetic flight into a dataset folder',
        description='Renders a scenario (a manifest in bags/ or a path to one) over a real '
                    'orthophoto with the calibrated, distorted MAV camera, and writes the '
                    f'dataset folder: bag, camchain.yaml, map.png, map_pose.yaml, mocap.yaml. '
                    f'Scenarios: {names}.')
    parser.add_argument('scenario', help='scenario name or manifest path')
    parser.add_argument('--out', type=output_folder, metavar='DIR',
                        help='dataset folder to write (default: bags/SCENARIO)')
    parser.add_argument('--duration', type=positive, metavar='S',
                        help="flight length in seconds (default: the manifest's)")
    parser.add_argument('--format', choices=BAG_FORMATS, default='mcap',
                        help='bag format (default mcap)')
    parser.add_argument('--force', action='store_true',
                        help='replace an existing dataset in the folder')
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Run the subcommand; returns the exit status."""
    scenario = load_scenario(args.scenario, args.duration)
    out: Path = args.out or Path('bags') / scenario.name
    if out.exists() and any(out.iterdir()):
        if not (args.force and is_dataset(out)):
            raise CommandError(f'{out}: exists and is not empty (use --force to replace a '
                               'dataset folder)')
        for bag in (out / 'bag', out / 'bag.bag'):
            remove_bag(bag)
    report = write_flight(scenario, out, args.format, progress_bar('rendering'))
    print(f'{scenario.name}: {report.frames} frames, {report.mocap_poses} mocap poses, '
          f'{scenario.duration_s:g} s of flight written to {out} in {report.seconds:.1f} s '
          f'({report.frames_per_second:.1f} frames/s)')
    return 0

