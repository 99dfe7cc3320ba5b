"""Map-based localization of micro air vehicles (ROS 2): see the README for the layers."""

import pkgutil

# The generated message package (feature_localizer.msg) lives only in the colcon install space;
# merging every `feature_localizer` directory on sys.path lets it be found even when this source
# tree comes first on the path (a Python started at the repository root).
__path__ = pkgutil.extend_path(__path__, __name__)

__version__ = '0.1.0'
