"""Find the package's data files (``msg/``, ``config/``, ``bags/``): source tree or install.

From a source checkout they sit beside the ``feature_localizer`` Python package; installed (a
colcon install space, a pip install), they are in ``share/feature_localizer/`` of the prefix the
package is installed in (setup.py's data files), of a prefix on ``AMENT_PREFIX_PATH`` or of this
Python's data prefix.
"""

from __future__ import annotations

import os
from pathlib import Path
import sysconfig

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
    package = Path(__file__).resolve().parent
    candidates = [package.parent / relative]
    prefixes = [package.parents[3]] if package.parent.parent.name.startswith('python') else []
    prefixes += [Path(p) for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    prefixes.append(Path(sysconfig.get_path('data')))
    for prefix in dict.fromkeys(prefixes):
        candidates.append(prefix / 'share' / 'feature_localizer' / relative)
    for path in candidates:
        if path.exists():
            return path
    raise PackageFileNotFoundError(f"package file '{relative}' not found; looked in: "
                                   f"{', '.join(str(p) for p in candidates)}")
