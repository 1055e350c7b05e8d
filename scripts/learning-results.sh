#!/usr/bin/env bash
# Table I-style learning results: 1,000,000-step runs of ppo, rnd and decomposed-rnd on Pusher-v0 and
# Carrier-v0 with carry_bot, three seeds each, two runs at a time (one per core), then a 10-episode
# deterministic evaluation of each. Seeds go in order so a partial run still covers every cell once.
#   usage: scripts/learning-results.sh [STEPS] [OUT_DIR]
# SOFTMANIP_BIN picks the binary (default target/release/softmanip; copy it elsewhere to keep
# rebuilding while the runs go on).
set -euo pipefail
cd "$(dirname "$0")/.."
export SOFTMANIP_BIN="${SOFTMANIP_BIN:-target/release/softmanip}"
steps="${1:-1000000}"
out="${2:-runs/table1}"
mkdir -p "$out"
jobs=()
for seed in 0 1 2; do
  for task in Pusher-v0 Carrier-v0; do
    for method in ppo rnd decomposed-rnd; do
      jobs+=("$task $method $seed")
    done
  done
done
run_one() {
  read -r task method seed <<<"$1"
  dir="$2/${task%-v0}-$method-s$seed"
  if [ ! -f "$dir/eval.json" ]; then
    rm -rf "$dir"
    "$SOFTMANIP_BIN" train --task "$task" --body carry_bot --method "$method" \
      --steps "$3" --seed "$seed" --out "$dir" --quiet >"$2/${task%-v0}-$method-s$seed.log" 2>&1
    "$SOFTMANIP_BIN" eval --run "$dir" --episodes 10 --json >"$dir/eval.json"
  fi
  echo "$task $method seed $seed: $(cat "$dir/eval.json")"
}
export -f run_one
printf '%s\n' "${jobs[@]}" | xargs -P 2 -I{} bash -c 'run_one "$@"' _ {} "$out" "$steps"
"$SOFTMANIP_BIN" results --runs "$out" --out docs/results
