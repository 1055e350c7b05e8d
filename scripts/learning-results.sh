#!/usr/bin/env bash
# Table I-style learning results with carry_bot: 1,000,000-step runs of ppo, rnd and decomposed-rnd
# on Pusher-v0 and Carrier-v0 (β = 1, the default), the two RND methods again with β = 0.1, three
# seeds each, then a 10-episode deterministic evaluation of each run and the summary
# (`softmanip results`).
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
# Seed 0 of every cell (β variants included), then the other seeds of the main table, then theirs.
jobs=()
for task in Pusher-v0 Carrier-v0; do
  for variant in ppo rnd decomposed-rnd rnd:0.1 decomposed-rnd:0.1; do
    jobs+=("$task $variant 0")
  done
done
for seed in 1 2; do
  for task in Pusher-v0 Carrier-v0; do
    for variant in ppo rnd decomposed-rnd; do
      jobs+=("$task $variant $seed")
    done
  done
done
for seed in 1 2; do
  for task in Pusher-v0 Carrier-v0; do
    for variant in rnd:0.1 decomposed-rnd:0.1; do
      jobs+=("$task $variant $seed")
    done
  done
done

run_one() {
  local task method beta seed name dir extra=()
  read -r task method seed <<<"$1"
  beta="${method#*:}"
  if [ "$beta" != "$method" ]; then
    method="${method%%:*}"
    name="${task%-v0}-$method-beta$beta-s$seed"
    extra=(--set "beta=$beta")
  else
    name="${task%-v0}-$method-s$seed"
  fi
  dir="$out/$name"
  mkdir "$dir.claim" 2>/dev/null || return 0
  if [ ! -f "$dir/eval.json" ]; then
    rm -rf "$dir"
    "$bin" train --task "$task" --body carry_bot --method "$method" "${extra[@]}" \
      --steps "$steps" --seed "$seed" --out "$dir" --quiet >"$dir.log" 2>&1
    "$bin" eval --run "$dir" --episodes 10 --json >"$dir.eval.tmp" && mv "$dir.eval.tmp" "$dir/eval.json"
  fi
  echo "$name: $(cat "$dir/eval.json")"
}

worker() {
  for job in "${jobs[@]}"; do
    run_one "$job" || echo "$job failed (see its .log)"
  done
}
for _ in $(seq "$workers"); do
  worker &
done
wait
rm -rf "$out"/*.claim
"$bin" results --runs "$out" --out docs/results
