"""Map-based localization of micro air vehicles (ROS 2): see the README for the layers."""

from importlib.metadata import PackageNotFoundError, version
import pkgutil

# The generated message package (feature_localizer.msg) lives only in the colcon install space;
# merging every `feature_localizer` directory on sys.path lets it be found even when this source
# tree comes first on the path (a Python started at the repository root).
__path__ = pkgutil.extend_path(__path__, __name__)

try:
    __version__ = version(__name__)  # package.xml's, through setup.py
except PackageNotFoundError:  # a source tree that was never installed
    __version__ = 'unknown'
