#!/usr/bin/env bash
# Trains decomposed RND on Pusher-v0 (seed 0, 100,352 steps) twice: over DDS with real EvoGym as the
# state source (evogym.launch.yaml + evogym_source.py, inside a loopback-only network namespace),
# and in process on our simulator; then plots both (docs/evogym/curves.png) and prints where they
# part. Run from the repository root after `cargo build --release`:
#   examples/evogym_source/run.sh
set -euo pipefail
cd "$(dirname "$0")/../.."
trap 'echo "evogym run: failed at line $LINENO: $BASH_COMMAND" >&2' ERR
examples/evogym_source/setup.sh
bin=target/release/softmanip
evo=runs/evogym-pusher-decomposed-rnd-s0
ours=runs/ours-pusher-decomposed-rnd-s0
rm -rf "$evo" "$ours"
start=$(date +%s)
scripts/loopback-only bash -c "
  $bin launch examples/evogym_source/evogym.launch.yaml & launch=\$!
  .venv-evogym/bin/python examples/evogym_source/evogym_source.py --task Pusher-v0 & source=\$!
  wait \$launch
  wait \$source"
echo "evogym run: DDS + EvoGym training took $(($(date +%s) - start)) s"
$bin train --task Pusher-v0 --method decomposed-rnd --seed 0 --steps 100352 --quiet --out "$ours"
mkdir -p docs/evogym
.venv-evogym/bin/python examples/evogym_source/compare.py "$evo" "$ours" docs/evogym/curves.png
