#!/usr/bin/env bash
# Checks that two softmanip binaries train the same runs to the bit: every method on every task,
# a short run each, comparing config.json, the metrics (wall-clock fields left out) and the
# checkpoint's tensors and state. For refactors and speed work that must not change a number.
#   scripts/same-runs.sh OLD_BINARY NEW_BINARY [STEPS]
set -euo pipefail
old=$1 new=$2 steps=${3:-4096}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
methods="ppo gsde rnd decomposed-rnd e3b pseudo-counts disagreement ngu"
tasks="Pusher-v0 Carrier-v0 Lifter-v0 Catcher-v0 Thrower-v0"
digest() { # run folder -> one line per file
  python3 - "$1" <<'PY'
import hashlib, json, pathlib, sys
run = pathlib.Path(sys.argv[1])
def timing(key):
    return key == "charts/SPS" or key.startswith("time/")
lines = [json.dumps({k: v for k, v in json.loads(l).items() if not timing(k)}, sort_keys=True)
         for l in (run / "metrics.jsonl").read_text().splitlines()]
print("metrics", hashlib.sha256("\n".join(lines).encode()).hexdigest())
for name in ("config.json", "checkpoint/tensors.ot", "checkpoint/state.json"):
    print(name, hashlib.sha256((run / name).read_bytes()).hexdigest())
PY
}
failed=0
i=0
for task in $tasks; do
  for method in $methods; do
    seed=$((i % 5)); i=$((i + 1))
    for side in old new; do
      "${!side}" train --task "$task" --method "$method" --steps "$steps" --seed "$seed" \
        --out "$work/$side-$task-$method" --quiet >/dev/null
    done
    if diff <(digest "$work/old-$task-$method") <(digest "$work/new-$task-$method") >/dev/null; then
      echo "same      $task $method seed $seed"
    else
      echo "DIFFERENT $task $method seed $seed"; failed=1
    fi
  done
done
exit $failed
