#!/usr/bin/env bash
# The learning results of the paper's protocol as this project runs it (issue 7): 1,000,000-step runs
# on each task's hand-designed body (the default --body), β = 1, κ = 0, the default intrinsic
# integration ("advantage", as SB3 + RLeXplore apply bonuses), then a 10-episode deterministic
# evaluation of each run. Order: seed 0 of ppo / rnd / decomposed-rnd on Pusher-v0 and Carrier-v0,
# seed 0 of the five other Table I methods on Pusher-v0, then seeds 1 and 2 of the first six.
# Workers claim jobs atomically (mkdir), so more can be started later; finished runs are skipped.
#   usage: scripts/learning-results.sh [STEPS] [OUT_DIR] [WORKERS]
# SOFTMANIP_BIN picks the binary (default target/release/softmanip; copy it elsewhere to keep
# rebuilding while the runs go on).
set -euo pipefail
cd "$(dirname "$0")/.."
steps="${1:-1000000}"
out="${2:-runs/table1}"
workers="${3:-2}"
bin="${SOFTMANIP_BIN:-target/release/softmanip}"
mkdir -p "$out"
jobs=()
for task in Pusher-v0 Carrier-v0; do
  for method in ppo rnd decomposed-rnd; do
    jobs+=("$task $method 0")
  done
done
for method in gsde e3b pseudo-counts disagreement ngu; do
  jobs+=("Pusher-v0 $method 0")
done
for seed in 1 2; do
  for task in Pusher-v0 Carrier-v0; do
    for method in ppo rnd decomposed-rnd; do
      jobs+=("$task $method $seed")
    done
  done
done

run_one() {
  local task method seed name dir
  read -r task method seed <<<"$1"
  name="${task%-v0}-$method-s$seed"
  dir="$out/$name"
  mkdir "$dir.claim" 2>/dev/null || return 0
  if [ ! -f "$dir/eval.json" ]; then
    if [ -f "$dir/checkpoint/state.json" ]; then
      "$bin" train --out "$dir" --resume --quiet >>"$dir.log" 2>&1
    else
      rm -rf "$dir"
      "$bin" train --task "$task" --method "$method" --steps "$steps" --seed "$seed" \
        --out "$dir" --quiet >"$dir.log" 2>&1
    fi
    "$bin" eval --run "$dir" --episodes 10 --json >"$dir.eval.tmp" && mv "$dir.eval.tmp" "$dir/eval.json"
  fi
  echo "$name: $(cat "$dir/eval.json")"
}

worker() {
  for job in "${jobs[@]}"; do
    run_one "$job" || echo "FAILED: $job"
  done
}

for _ in $(seq "$workers"); do
  worker &
done
wait
