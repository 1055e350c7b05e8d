#!/usr/bin/env bash
# The main job on a fresh machine (the README's run command): set-up, build, a short simulated
# rollout of carry_bot on each of the five tasks, then a short decomposed-RND training run on
# Pusher-v0 that ends with its evaluation and a learning-curve plot.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/setup.sh
cargo build --release --locked
for task in Pusher-v0 Carrier-v0 Lifter-v0 Catcher-v0 Thrower-v0; do
  ./target/release/softmanip sim rollout --task "$task" --body carry_bot --steps 200
done
rm -rf runs/demo
./target/release/softmanip train --task Pusher-v0 --body carry_bot --method decomposed-rnd \
  --steps "${SOFTMANIP_DEMO_STEPS:-61440}" --seed 0 --out runs/demo
./target/release/softmanip eval --run runs/demo --episodes 3
echo "learning curve: runs/demo/learning_curve.png"
