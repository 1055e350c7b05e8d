#!/usr/bin/env bash
# Creates .venv-rclpy (git-ignored): a real ROS 2 Kilted rclpy on Fast DDS from PyPI's ros-kilted-*
# wheels, and softmanip_msgs (msgs/) built against it with colcon into .venv-rclpy/msgs-ws/install.
# The rclpy peer tests use it; it is also how a user gets rclpy + softmanip_msgs without a ROS 2
# install (README, "ROS 2"). Needs Python 3.11 (the wheels' ABI), a C/C++ compiler and PyPI.
# Cached: a second run only compares a stamp of the requirements and the interface files.
#   usage: scripts/setup-rclpy.sh            then: source .venv-rclpy/env.sh
set -euo pipefail
trap 'echo "setup-rclpy: failed at line $LINENO: $BASH_COMMAND" >&2' ERR
root="$(cd "$(dirname "$0")/.." && pwd)"
venv="$root/.venv-rclpy"
python="${SOFTMANIP_RCLPY_PYTHON:-python3.11}"
stamp="$(cat "$root/scripts/rclpy-requirements.txt" "$root/scripts/rclpy-constraints.txt" "$root"/msgs/package.xml "$root"/msgs/CMakeLists.txt \
  "$root"/msgs/msg/*.msg | sha256sum | cut -d' ' -f1)"
if [ -f "$venv/.installed" ] && [ "$(cat "$venv/.installed")" = "$stamp" ]; then
  exit 0
fi
if ! command -v "$python" >/dev/null; then
  echo "setup-rclpy: $python not found (ROS 2 Kilted's wheels are built for Python 3.11; set SOFTMANIP_RCLPY_PYTHON)" >&2
  exit 1
fi
rm -f "$venv/.installed"
[ -x "$venv/bin/python" ] || "$python" -m venv "$venv"
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check \
  -r "$root/scripts/rclpy-requirements.txt" -c "$root/scripts/rclpy-constraints.txt"

# The wheels' CMake exports name the include folders of the image they were built in; point them at
# this venv's Python and numpy so find_package works in colcon.
py_include="$("$venv/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["include"])')"
np_include="$("$venv/bin/python" -c 'import numpy; print(numpy.get_include())')"
# Already patched files (a rerun after an interrupted set-up) match nothing: not an error.
unpatched="$(grep -rl /opt/python/cp311 "$venv/share" --include='*.cmake' 2>/dev/null || true)"
for f in $unpatched; do
  sed -i "s#/opt/python/cp311-cp311/include/python3.11#$py_include#g;
          s#/opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/_core/include#$np_include#g" "$f"
done

libs="$venv/lib:$(ls -d "$venv"/lib/python3.11/site-packages/ros_*.libs 2>/dev/null | tr '\n' ':')"
ws="$venv/msgs-ws"
rm -rf "$ws"
mkdir -p "$ws/src/softmanip_msgs"
cp -r "$root/msgs/package.xml" "$root/msgs/CMakeLists.txt" "$root/msgs/msg" "$ws/src/softmanip_msgs/"
(
  cd "$ws"
  PATH="$venv/bin:$PATH" AMENT_PREFIX_PATH="$venv" CMAKE_PREFIX_PATH="$venv" \
    LD_LIBRARY_PATH="$libs${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}" \
    colcon --log-base "$ws/log" build --event-handlers console_direct- \
    --cmake-args -DPython3_EXECUTABLE="$venv/bin/python3" -DBUILD_TESTING=OFF >"$ws/build.log" 2>&1 ||
    { tail -40 "$ws/build.log" >&2; echo "setup-rclpy: colcon build of msgs/ failed (log: $ws/build.log)" >&2; exit 1; }
)
site="$(ls -d "$ws"/install/softmanip_msgs/lib/python3*/site-packages)"

# One file to source: rclpy + softmanip_msgs, Fast DDS, no ROS 2 install.
cat >"$venv/env.sh" <<EOF
export AMENT_PREFIX_PATH="$ws/install/softmanip_msgs:$venv\${AMENT_PREFIX_PATH:+:\$AMENT_PREFIX_PATH}"
export PYTHONPATH="$site\${PYTHONPATH:+:\$PYTHONPATH}"
export LD_LIBRARY_PATH="$ws/install/softmanip_msgs/lib:$libs\${LD_LIBRARY_PATH:+:\$LD_LIBRARY_PATH}"
export RMW_IMPLEMENTATION=rmw_fastrtps_cpp
export PATH="$venv/bin:\$PATH"
EOF
# shellcheck disable=SC1091
source "$venv/env.sh"
"$venv/bin/python" -c 'import rclpy, softmanip_msgs.msg' ||
  { echo "setup-rclpy: rclpy cannot import softmanip_msgs" >&2; exit 1; }
echo "$stamp" >"$venv/.installed"
echo "rclpy venv ready: source $venv/env.sh"
