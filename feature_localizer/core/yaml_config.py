"""Reading yaml configuration files so that every failure names the file and the key."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from feature_localizer.core.rigid_transform import FloatArray
from feature_localizer.errors import ConfigError


def load_yaml_mapping(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Parse a yaml file whose top level is a mapping.

    Raises
    ------
    ConfigError
        If the file cannot be read, is not valid yaml (the message gives line and column) or its
        top level is not a mapping.

    """
    file = Path(path)
    try:
        text = file.read_text(encoding='utf-8')
    except OSError as err:
        raise ConfigError(file, None, f'cannot read: {err.strerror or err}') from err
    except UnicodeDecodeError as err:
        raise ConfigError(file, None, f'not UTF-8 text (byte {err.start} is 0x'
                          f'{err.object[err.start]:02x})') from err
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as err:
        mark = getattr(err, 'problem_mark', None)
        where = f' at line {mark.line + 1}, column {mark.column + 1}' if mark else ''
        problem = getattr(err, 'problem', None) or str(err)
        raise ConfigError(file, None, f'invalid yaml{where}: {problem}') from err
    if not isinstance(doc, dict):
        raise ConfigError(file, None, f'expected a mapping at the top, got {type(doc).__name__}')
    return doc


def require(doc: dict[str, Any], key: str, path: str | os.PathLike[str]) -> Any:
    """Value of ``key`` in ``doc``; a missing key raises `ConfigError` naming file and key."""
    if key not in doc:
        raise ConfigError(path, key, 'missing')
    return doc[key]


def read_matrix(
    doc: dict[str, Any], key: str, shape: tuple[int, ...], path: str | os.PathLike[str],
) -> FloatArray:
    """Numeric array stored under ``key`` as a (nested) yaml list of exactly ``shape``.

    Returns
    -------
    ndarray, float64, of ``shape``

    Raises
    ------
    ConfigError
        If the key is missing, the value is not numeric, not finite, or of another shape.

    """
    return to_matrix(require(doc, key, path), key, shape, path)


def to_matrix(
    value: Any, key: str, shape: tuple[int, ...], path: str | os.PathLike[str],
) -> FloatArray:
    """Check that ``value`` (read from ``key`` of the file) is numeric, finite, of ``shape``."""
    try:
        array = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise ConfigError(path, key, f'expected numbers of shape {_shape(shape)}') from err
    if array.shape != shape:
        raise ConfigError(
            path, key, f'expected shape {_shape(shape)}, got {_shape(array.shape)}')
    if not np.all(np.isfinite(array)):
        raise ConfigError(path, key, 'has non-finite entries')
    return array


def _shape(shape: tuple[int, ...]) -> str:
    return '×'.join(str(n) for n in shape) if shape else 'scalar'
