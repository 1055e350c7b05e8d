#!/usr/bin/env bash
# Creates .venv-peers (git-ignored) with the third-party ROS 2 readers and DDS peer the peer tests
# use: mcap + mcap-ros2-support, rosbags, cyclonedds. Run from anywhere; needs PyPI.
set -euo pipefail
trap 'echo "setup-venv: failed at line $LINENO: $BASH_COMMAND" >&2' ERR
root="$(cd "$(dirname "$0")/../.." && pwd)"
python="${PYTHON:-python3}"
[ -x "$root/.venv-peers/bin/python" ] || "$python" -m venv "$root/.venv-peers"
"$root/.venv-peers/bin/python" -m pip install --quiet --disable-pip-version-check \
  -r "$root/scripts/peers-requirements.txt"
echo "peer venv ready: $root/.venv-peers/bin/python"
