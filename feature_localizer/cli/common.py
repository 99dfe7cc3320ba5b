"""What several subcommands share: reading images, options and their checks, writing JSON.

Option values are checked when the command line is parsed, before any work: numbers by
`number` (finite, in range), output paths by `output_file`, `output_image`, `output_figure`
and `output_folder` (the folder exists and takes a file, the format is one the writer knows), so
a long evaluation never ends in an error about where to put its results.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence
import math
import os
from pathlib import Path
import sys
import tempfile
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray
import yaml

from feature_localizer.core.features import create_feature_algorithm, known_algorithms, to_uint8
from feature_localizer.errors import FeatureLocalizerError


class CommandError(FeatureLocalizerError):
    """Bad command-line input: the message is printed as one line."""


def read_image(path: str | os.PathLike[str]) -> NDArray[np.uint8]:
    """Read an image file as stored (grayscale stays grayscale, colour is BGR), as 8 bits."""
    if not Path(path).is_file():
        raise CommandError(f'{path}: no such file')
    image = cv2.imread(os.fspath(path), cv2.IMREAD_UNCHANGED)
    if image is None or image.size == 0:
        raise CommandError(f'{path}: cannot read the image (missing or not an image file)')
    return to_uint8(image)


def write_image(path: str | os.PathLike[str], image: NDArray[Any]) -> None:
    """Write an image file (8 or 16 bit), its format chosen by the extension."""
    if image.size == 0:
        raise CommandError(f'{path}: the image has no pixels ({image.shape})')
    try:
        written = cv2.imwrite(os.fspath(path), image)
    except cv2.error as err:
        raise CommandError(f'{path}: cannot write the image: {err.msg}') from err
    if not written:
        raise CommandError(f'{path}: cannot write the image')


# --- option types: checked while parsing, before any work ----------------------------------

def number(low: float | None = None, high: float | None = None, *, integer: bool = False,
           open_low: bool = False) -> Callable[[str], Any]:
    """Return an argparse type: a finite number in [low, high] (``(low, high]`` if open_low)."""
    def parse(text: str) -> float | int:
        try:
            value: float | int = int(text) if integer else float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"expected {'an integer' if integer else 'a number'}, got '{text}'") from None
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f'must be finite, got {text}')
        if low is not None and (value <= low if open_low else value < low):
            raise argparse.ArgumentTypeError(f"must be {'>' if open_low else '≥'} {low:g}, "
                                             f'got {text}')
        if high is not None and value > high:
            raise argparse.ArgumentTypeError(f'must be ≤ {high:g}, got {text}')
        return value

    return parse


positive = number(0.0, open_low=True)
non_negative = number(0.0)
at_least_one = number(1, integer=True)


def output_file(text: str) -> Path:
    """Return an argparse type's value: a file path whose folder exists and can be written."""
    path = Path(text)
    if path.is_dir():
        raise argparse.ArgumentTypeError(f'{text} is a folder, not a file')
    _check_writable_folder(path.parent if str(path.parent) else Path('.'), text)
    return path


def output_image(text: str) -> Path:
    """Like `output_file`, and the extension is an image format OpenCV writes."""
    path = output_file(text)
    if not cv2.haveImageWriter(str(path)):
        raise argparse.ArgumentTypeError(f"{text}: OpenCV writes no image format named "
                                         f"'{path.suffix}' (use .png or .jpg)")
    return path


def output_figure(text: str) -> Path:
    """Like `output_file`, and the extension is a format matplotlib saves figures in."""
    from matplotlib.figure import Figure

    path = output_file(text)
    formats = Figure().canvas.get_supported_filetypes()
    if path.suffix.lstrip('.').lower() not in formats:
        raise argparse.ArgumentTypeError(f"{text}: figures are saved as "
                                         f"{', '.join('.' + f for f in sorted(formats))}")
    return path


def output_folder(text: str) -> Path:
    """Return an argparse type's value: a folder that exists or can be made, and takes files."""
    path = Path(text)
    if path.exists() and not path.is_dir():
        raise argparse.ArgumentTypeError(f'{text} is a file, not a folder')
    existing = path
    while not existing.exists():
        existing = existing.parent
    _check_writable_folder(existing, text)
    return path


def _check_writable_folder(folder: Path, text: str) -> None:
    if not folder.is_dir():
        raise argparse.ArgumentTypeError(f'{text}: folder {folder} does not exist')
    try:  # the real test: as root, permission bits say nothing; read-only mounts still refuse
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as err:
        raise argparse.ArgumentTypeError(f'{text}: cannot write in {folder}: '
                                         f'{err.strerror or err}') from None


def add_algorithm_options(parser: argparse.ArgumentParser) -> None:
    """Add ``--algorithm`` and repeatable ``--param NAME=VALUE`` to a subcommand."""
    parser.add_argument('--algorithm', default='SIFT', metavar='NAME',
                        help=f"feature algorithm (default SIFT): {', '.join(known_algorithms())}")
    parser.add_argument('--param', action='append', default=[], metavar='NAME=VALUE',
                        help='algorithm parameter, e.g. max_features=1000 (repeatable)')


def algorithm_params(pairs: list[str]) -> dict[str, Any]:
    """Parse ``NAME=VALUE`` strings; values are read as yaml scalars (numbers, true/false)."""
    params = {}
    for pair in pairs:
        name, equals, value = pair.partition('=')
        if not equals or not name:
            raise CommandError(f"--param takes NAME=VALUE, got '{pair}'")
        params[name] = yaml.safe_load(value)
    return params


def add_algorithm_list_option(parser: argparse.ArgumentParser, default: Sequence[str]) -> None:
    """Add ``--algorithm NAME [NAME ...]`` (repeatable too; default: ``default``)."""
    parser.add_argument('--algorithm', action='extend', nargs='+', metavar='NAME',
                        help=f"one or more, e.g. --algorithm SIFT ORB (default: "
                             f"{', '.join(default)})")


def add_dataset_run_options(parser: argparse.ArgumentParser, default: Sequence[str]) -> None:
    """Add ``DATASET``, a repeatable ``--algorithm`` and ``--every N`` to a subcommand."""
    parser.add_argument('dataset', metavar='DATASET')
    add_algorithm_list_option(parser, default)
    parser.add_argument('--every', type=at_least_one, default=1, metavar='N',
                        help='use every N-th frame only (default 1: all)')


def chosen_algorithms(names: list[str] | None, default: Sequence[str]) -> list[str]:
    """Return the ``--algorithm`` names (or ``default``), each checked before any work.

    Raises
    ------
    ValueError
        For an unknown algorithm, listing the known ones.

    """
    algorithms = list(dict.fromkeys(names or default))  # each once, in the order given
    for name in algorithms:
        create_feature_algorithm(name)
    return algorithms


def print_warnings(lines: Sequence[str]) -> None:
    """Print each line on stderr as a warning."""
    for line in lines:
        print(f'warning: {line}', file=sys.stderr)


def progress_bar(label: str) -> Callable[[int, int], None] | None:
    """Return a one-line progress bar on stderr, or None when stderr is not a terminal."""
    if not sys.stderr.isatty():
        return None

    def show(done: int, total: int) -> None:
        filled = 30 * done // max(total, 1)
        print(f'\r{label} [{"#" * filled}{"." * (30 - filled)}] {done}/{total}',
              end='\n' if done >= total else '', file=sys.stderr, flush=True)

    return show
