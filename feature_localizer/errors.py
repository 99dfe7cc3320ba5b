"""The package's exceptions: bad input and I/O, never estimation failure (that is a value)."""

from __future__ import annotations

import os


class FeatureLocalizerError(Exception):
    """Root of every error this package raises on purpose."""


class ConfigError(FeatureLocalizerError):
    """A configuration file is missing, unreadable or does not hold what it must.

    The message always names the file and, where one is to blame, the key.
    """

    def __init__(self, path: str | os.PathLike[str], key: str | None, reason: str) -> None:
        self.path = os.fspath(path)
        self.key = key
        self.reason = reason
        where = f"{self.path}: key '{key}'" if key is not None else self.path
        super().__init__(f'{where}: {reason}')
