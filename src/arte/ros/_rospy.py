"""Import rospy and the message modules from Debian's system packages.

Debian installs ROS1's Python modules in /usr/lib/python3/dist-packages, which a virtual
environment does not see; that folder is appended (not prepended: the environment's own
packages win) before the import.
"""

from __future__ import annotations

import importlib
import sys
from types import ModuleType

from arte.core.errors import DependencyError

DEBIAN_DIST = "/usr/lib/python3/dist-packages"
PACKAGES = (
    "ros-core python3-rospy python3-sensor-msgs python3-nav-msgs python3-geometry-msgs "
    "python3-tf2-msgs python3-diagnostic-msgs python3-std-srvs"
)


def ros_module(name: str) -> ModuleType:
    """Import `name` (rospy, sensor_msgs.msg, ...), from Debian's folder if needed."""
    try:
        return importlib.import_module(name)
    except ImportError:
        pass
    if DEBIAN_DIST not in sys.path:
        sys.path.append(DEBIAN_DIST)
    try:
        return importlib.import_module(name)
    except ImportError as exc:
        raise DependencyError(
            f"ROS1 module {name!r} is missing ({exc}); on Debian: apt-get install {PACKAGES}"
        ) from None
