"""Write a JSON document: the one writer of every ``--json`` output and results file."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from feature_localizer.errors import FeatureLocalizerError


class OutputError(FeatureLocalizerError):
    """An output file could not be written; the message names it."""


def write_json(path: str | os.PathLike[str], document: Any) -> None:
    """Write ``document`` as indented UTF-8 JSON (NaN written as ``NaN``, as Python reads it).

    Raises
    ------
    OutputError
        Naming the file and the reason.

    """
    try:
        Path(path).write_text(json.dumps(document, indent=1, allow_nan=True) + '\n',
                              encoding='utf-8')
    except OSError as err:
        raise OutputError(f'{path}: cannot write: {err.strerror or err}') from err
