#!/usr/bin/env bash
# The system packages the tests need, installed from Debian's archive: ROS1 for the node's tests
# (a real roscore, rospy, `rosbag play`, the message modules). One list, shared by `make test`
# and `.ci/run`. Everything else comes from PyPI (Makefile).
#
#   scripts/system-packages.sh           install what is missing (as root, or through sudo -n)
#   scripts/system-packages.sh --check   exit 0 if all are installed, 1 if not (installs nothing)
set -euo pipefail
PACKAGES=(ros-core python3-rospy python3-rosbag python3-sensor-msgs python3-nav-msgs
  python3-geometry-msgs python3-tf2-msgs python3-tf2-ros python3-diagnostic-msgs python3-std-srvs)

missing=()
for p in "${PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ "${#missing[@]}" -eq 0 ]; then
  exit 0
fi
if [ "${1:-}" = "--check" ]; then
  exit 1
fi
if ! command -v apt-get >/dev/null; then
  echo "system packages: no apt-get here; the ROS tests will skip (install ROS1: ${missing[*]})"
  exit 0
fi
if [ "$(id -u)" = 0 ]; then
  SUDO=()
elif command -v sudo >/dev/null && sudo -n true 2>/dev/null; then
  SUDO=(sudo -n)
else
  echo "system packages: not root, so the ROS tests will skip; to run them: sudo $0"
  exit 0
fi
echo "system packages: installing ${missing[*]}"
"${SUDO[@]}" apt-get update -qq
"${SUDO[@]}" env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends \
  "${missing[@]}" >/dev/null
