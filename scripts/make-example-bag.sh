#!/usr/bin/env bash
# Remakes bags/example_pusher, the small bag the README's replay and render commands use:
# launch_scripts/example_bag.launch.yaml (256 lockstep steps of decomposed RND on Pusher-v0, with
# markers), inside a loopback-only network namespace since it opens DDS. Needs a release build.
# Run it again after a change to softmanip_msgs, then commit the bag.
set -euo pipefail
cd "$(dirname "$0")/.."
bin=target/release/softmanip
[[ -x $bin ]] || { echo "make-example-bag: no $bin; run cargo build --release first" >&2; exit 1; }
rm -rf bags/example_pusher runs/example_pusher
scripts/loopback-only "$bin" launch launch_scripts/example_bag.launch.yaml
"$bin" bag info bags/example_pusher
du -sh bags/example_pusher
