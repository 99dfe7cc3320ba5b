"""Entry point of ``feature-localizer``: dispatches to the subcommands.

The subcommands' modules (OpenCV, rosbags, ...) are imported inside `main`, so that a Ctrl-C
while they load ends the command as quietly as one during its work.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
import importlib
import os
import sys

from feature_localizer import __version__
from feature_localizer.errors import FeatureLocalizerError

#: The subcommands' modules in `feature_localizer.cli`, in the order ``--help`` lists them.
SUBCOMMANDS = ('features_command', 'match_command', 'mpp_command', 'synth_command',
               'extract_command', 'evaluate_command', 'calibrate_command', 'experiment_command',
               'bench_command', 'main_command', 'launch_command')


def build_parser() -> argparse.ArgumentParser:
    """Build the argument parser with every subcommand."""
    parser = argparse.ArgumentParser(
        prog='feature-localizer',
        description='Map-based localization of micro air vehicles: tools that work without a '
                    'running ROS graph.')
    parser.add_argument('--version', action='version', version=f'%(prog)s {__version__}')
    subcommands = parser.add_subparsers(title='subcommands', metavar='SUBCOMMAND',
                                        dest='command', required=True)
    for name in SUBCOMMANDS:
        importlib.import_module(f'feature_localizer.cli.{name}').add_parser(subcommands)
    return parser


#: Exit status when the reader of our output went away (``| head``), as for a process that
#: SIGPIPE ended (128 + 13).
BROKEN_PIPE_STATUS = 141
#: Exit status after Ctrl-C, as for a process that SIGINT ended (128 + 2).
INTERRUPTED_STATUS = 130


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``feature-localizer``; bad input is one line on stderr and exit status 2."""
    command = 'feature-localizer'
    try:
        args = build_parser().parse_args(argv)
        command = f'feature-localizer {args.command}'
        status: int = args.run(args)
        sys.stdout.flush()
    except (FeatureLocalizerError, ValueError) as err:
        print(f'{command}: error: {err}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f'{command}: interrupted', file=sys.stderr)
        return INTERRUPTED_STATUS
    except BrokenPipeError:
        # the rest of the output has nowhere to go; keep Python from failing on it at exit
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return BROKEN_PIPE_STATUS
    return status
