"""What several subcommands share: reading images, algorithm options, writing JSON."""

from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence
import json
import os
from pathlib import Path
import sys
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray
import yaml

from feature_localizer.core.features import create_feature_algorithm, known_algorithms
from feature_localizer.errors import FeatureLocalizerError


class CommandError(FeatureLocalizerError):
    """Bad command-line input: the message is printed as one line."""


def read_image(path: str | os.PathLike[str]) -> NDArray[np.uint8]:
    """Read an image file as stored (grayscale stays grayscale, colour is BGR)."""
    if not Path(path).is_file():
        raise CommandError(f'{path}: no such file')
    image = cv2.imread(os.fspath(path), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise CommandError(f'{path}: cannot read the image (missing or not an image file)')
    if image.dtype != np.uint8:
        image = cv2.convertScaleAbs(image, alpha=255.0 / max(float(image.max()), 1.0))
    return np.asarray(image, np.uint8)


def write_image(path: str | os.PathLike[str], image: NDArray[Any]) -> None:
    """Write an image file (8 or 16 bit), its format chosen by the extension."""
    if not cv2.imwrite(os.fspath(path), image):
        raise CommandError(f'{path}: cannot write the image')


def write_json(path: str | os.PathLike[str], document: Any) -> None:
    """Write a JSON document (indented, UTF-8)."""
    try:
        Path(path).write_text(json.dumps(document, indent=1) + '\n', encoding='utf-8')
    except OSError as err:
        raise CommandError(f'{path}: cannot write: {err.strerror}') from err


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
    """Add a repeatable ``--algorithm NAME`` (default: ``default``) to a subcommand."""
    parser.add_argument('--algorithm', action='append', metavar='NAME',
                        help=f"repeatable (default: {', '.join(default)})")


def add_dataset_run_options(parser: argparse.ArgumentParser, default: Sequence[str]) -> None:
    """Add ``DATASET``, a repeatable ``--algorithm`` and ``--every N`` to a subcommand."""
    parser.add_argument('dataset', metavar='DATASET')
    add_algorithm_list_option(parser, default)
    parser.add_argument('--every', type=int, default=1, metavar='N',
                        help='use every N-th frame only (default 1: all)')


def chosen_algorithms(names: list[str] | None, default: Sequence[str]) -> list[str]:
    """Return the ``--algorithm`` names (or ``default``), each checked before any work.

    Raises
    ------
    ValueError
        For an unknown algorithm, listing the known ones.

    """
    algorithms = names or list(default)
    for name in algorithms:
        create_feature_algorithm(name)
    return algorithms


def positive_every(every: int) -> int:
    """Check ``--every``: at least 1."""
    if every < 1:
        raise CommandError(f'--every must be at least 1, got {every}')
    return every


def progress_bar(label: str) -> Callable[[int, int], None] | None:
    """Return a one-line progress bar on stderr, or None when stderr is not a terminal."""
    if not sys.stderr.isatty():
        return None

    def show(done: int, total: int) -> None:
        filled = 30 * done // max(total, 1)
        print(f'\r{label} [{"#" * filled}{"." * (30 - filled)}] {done}/{total}',
              end='\n' if done >= total else '', file=sys.stderr, flush=True)

    return show
