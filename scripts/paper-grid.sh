#!/usr/bin/env bash
# Runs the paper's protocol (issue 18) with one pinned build, so every summary of every cell comes
# from one implementation: Table I, then Table IV (its (0.9, 0.1) row reuses Table I's
# decomposed-RND summaries, same settings), then the β study. Resumable: rerun it after any stop;
# finished runs are skipped, interrupted ones resume from their checkpoints.
#
#   scripts/paper-grid.sh [COMMIT] [JOBS]     (default: d835c28, 2 jobs)
#
# The pinned commit's binary is built once in a git worktree under $GRID_HOME (default
# /tmp/softmanip-grid). The runs train at the lowest CPU priority, their scheduler group included,
# so builds and tests beside them keep the machine. Commit docs/results/ as runs finish: the
# summaries, provenance.tsv (which machine trained each) and machines.tsv (what each machine is).
set -euo pipefail
cd "$(dirname "$0")/.."
commit=$(git rev-parse --short=7 "${1:-d835c28}")
jobs=${2:-2}
home=${GRID_HOME:-/tmp/softmanip-grid}
tree="$home/tree-$commit"
binary="$home/softmanip-$commit"
scripts/setup-libtorch.sh
if [ ! -x "$binary" ]; then
  [ -d "$tree" ] || git worktree add --detach "$tree" "$commit"
  ln -sfn "$PWD/.libtorch" "$tree/.libtorch"
  (cd "$tree" && cargo build --release --locked)
  cp "$tree/target/release/softmanip" "$binary"
fi

# The six methods with a bonus run MKL, whose kernels depend on the CPU (Zen kernels on AMD,
# AVX-512 ones on some Intel parts), so a new machine first retrains the committed seed-0 runs'
# first steps. Where only those six differ, it trains PPO and gSDE (plain Rust) and nothing else:
# a cell's seeds must not come from two code paths. Where PPO or gSDE differ too, it trains nothing.
machine_line=$(scripts/machine-fingerprint.py "$binary")
machine=${machine_line%%$'\t'*}
methods_here=all
if ! awk -F'\t' -v id="$machine" '$1 == id && $7 ~ /^reproduces/ {found = 1} END {exit !found}' \
    docs/results/machines.tsv; then
  echo "paper-grid: machine $machine is new to the grid; checking that it trains the committed runs' bits"
  check_log="$home/check-$machine.log"
  status=reproduces
  scripts/check-summaries.py "$binary" 32768 --seed 0 | tee "$check_log" || status=differs
  differing=$(grep -v '^ ' "$check_log" | awk '/different/ {print $1}' | sort -u | paste -sd, -)
  checked=$(grep -v '^ ' "$check_log" | awk '{print $1}' | sort -u | paste -sd, -)
  if [ "$status" = differs ] && [ -z "$differing" ]; then
    echo "paper-grid: the check of machine $machine failed (see $check_log)" >&2
    exit 1
  fi
  printf '%s\t%s\t%s: %s (first 32768 steps of seed 0; checked %s)\n' "$machine_line" "$(date -u +%F)" \
    "$status" "${differing:-none differ}" "$checked" >> docs/results/machines.tsv
  if [ "$status" = differs ]; then
    case ",$differing," in
      *,ppo,*|*,gsde,*)
        echo "paper-grid: PPO or gSDE train other bits on machine $machine; not training here" >&2
        exit 1 ;;
    esac
    methods_here=ppo,gsde
    echo "paper-grid: $differing train other bits here; training only PPO and gSDE on this machine"
  fi
fi
# Attributes each summary this run writes to this machine (docs/results/provenance.tsv).
scripts/record-provenance.py "$machine" --watch 60 &
watcher=$!
trap 'kill $watcher 2>/dev/null' EXIT

# Linux groups a session's processes for scheduling: nice alone would still give this one half
# of the machine against a build in another session.
echo 19 > "/proc/$$/autogroup" 2>/dev/null || true
renice -n 19 $$ >/dev/null

# Summaries of another commit would count as done (is_done compares settings only): remove them,
# loudly, before their grid runs. Their text stays in git history.
stale() { # grid -> summaries of that grid made at another commit than the pinned one
  python3 - "$1" "$commit" <<'EOF'
import glob, json, sys
grid, commit = sys.argv[1], sys.argv[2]
for path in sorted(glob.glob(f"docs/results/{grid}/*.json")):
    if not json.load(open(path)).get("git_commit", "").startswith(commit):
        print(path)
EOF
}
run_grid() { # grid spec, results folder name, extra args
  local spec=$1 name=$2
  shift 2
  # The runner resumes a run folder whose settings match, whatever build started it: a folder
  # from another build would finish as a hybrid of two implementations. Move such folders aside.
  local marker="runs/$name/.paper-grid-build"
  if [ -d "runs/$name" ] && [ "$(cat "$marker" 2>/dev/null)" != "$commit" ]; then
    local aside="runs/$name.before-$commit-$(date +%Y%m%d%H%M%S)"
    echo "paper-grid: runs/$name was not started by build $commit; moved to $aside"
    mv "runs/$name" "$aside"
  fi
  mkdir -p "runs/$name"
  echo "$commit" > "$marker"
  mapfile -t old < <(stale "$name")
  if [ ${#old[@]} -gt 0 ]; then
    echo "paper-grid: removing ${#old[@]} $name summaries made at other commits than $commit"
    rm -f "${old[@]}"
  fi
  "$binary" experiment run "$spec" --jobs "$jobs" "$@"
}

if [ "$methods_here" != all ]; then
  run_grid table1 table1 --methods "$methods_here"
  exit 0
fi
run_grid table1 table1
run_grid table4 table4
# The β grid as shipped today (`softmanip experiment plan beta`), written as a grid file because
# builds before it was shipped only read grid files.
cat > "$home/beta.toml" <<'EOF'
name = "beta"
tasks = ["Pusher-v0", "Carrier-v0", "Lifter-v0", "Catcher-v0", "Thrower-v0"]
methods = ["rnd", "decomposed-rnd"]
seeds = "0-4"
variants = [
  { name = "beta0.01", set = { beta = 0.01 } },
  { name = "beta0.1", set = { beta = 0.1 } },
]
EOF
run_grid "$home/beta.toml" beta
