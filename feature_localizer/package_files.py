"""Find the package's data files (``msg/``, ``config/``, ``bags/``): source tree or install.

From a source checkout they sit beside the ``feature_localizer`` Python package; from a colcon
install space they are in ``share/feature_localizer/`` of a prefix on ``AMENT_PREFIX_PATH``.
"""

from __future__ import annotations

import os
from pathlib import Path

from feature_localizer.errors import FeatureLocalizerError


class PackageFileNotFoundError(FeatureLocalizerError):
    """A data file of the package is in neither the source tree nor an install space."""


def package_file(relative: str) -> Path:
    """Return the path of ``relative`` (e.g. ``'config/camchain.yaml'``).

    Raises
    ------
    PackageFileNotFoundError
        Listing the places looked in.

    """
    candidates = [Path(__file__).resolve().parents[1] / relative]
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        if prefix:
            candidates.append(Path(prefix) / 'share' / 'feature_localizer' / relative)
    for path in candidates:
        if path.exists():
            return path
    raise PackageFileNotFoundError(f"package file '{relative}' not found; looked in: "
                                   f"{', '.join(str(p) for p in candidates)}")
