#!/usr/bin/env bash
# Checks that scripts/setup-rclpy.sh survives being interrupted at its worst point: after it has
# patched the wheels' CMake files (so a rerun finds nothing left to patch) and while colcon builds,
# before its stamp. It interrupts a run there and requires the next run to finish the set-up.
# scripts/test.sh runs it after set-up; it needs .venv-rclpy already made (about 40 s: one colcon build).
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
venv="$root/.venv-rclpy"
log="$(mktemp)"
trap 'rm -f "$log"' EXIT
rm -f "$venv/.installed" "$venv/msgs-ws/build.log"
setsid bash "$root/scripts/setup-rclpy.sh" >"$log" 2>&1 &
pid=$!
for _ in $(seq 600); do
  [ -s "$venv/msgs-ws/build.log" ] && break
  kill -0 "$pid" 2>/dev/null || break
  sleep 0.2
done
if ! kill -0 "$pid" 2>/dev/null; then
  echo "check-rclpy-rerun: setup-rclpy.sh ended before colcon started:" >&2
  cat "$log" >&2
  exit 1
fi
kill -INT -- "-$pid"
sleep 1
kill -TERM -- "-$pid" 2>/dev/null || true
wait "$pid" || true
if [ -f "$venv/.installed" ]; then
  echo "check-rclpy-rerun: the interrupted run wrote its stamp" >&2
  exit 1
fi
if grep -rlq /opt/python/cp311 "$venv/share" --include='*.cmake' 2>/dev/null; then
  echo "check-rclpy-rerun: the interrupted run had not patched the CMake files yet" >&2
  exit 1
fi
bash "$root/scripts/setup-rclpy.sh"
test -f "$venv/.installed"
echo "check-rclpy-rerun: an interrupted rclpy set-up is finished by the next run"
