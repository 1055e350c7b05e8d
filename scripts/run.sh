#!/usr/bin/env bash
# The main job on a fresh machine (the README's run command): set-up, build, then a short simulated
# rollout of carry_bot on each of the five tasks, printing what happened.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/setup.sh
cargo build --release --locked
for task in Pusher-v0 Carrier-v0 Lifter-v0 Catcher-v0 Thrower-v0; do
  ./target/release/softmanip sim rollout --task "$task" --body carry_bot --steps 200
done
