#!/usr/bin/env bash
# The whole test suite on a fresh Debian/Ubuntu machine with Rust and Python 3 (the README's test
# command): set-up, build, then every test inside a loopback-only network namespace, because the
# tests open DDS and DDS discovery multicasts on every interface it finds.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/setup.sh
# Set-up must survive an interruption at its worst point (issue 21): interrupt the rclpy set-up
# mid-build and require the next run to finish it.
scripts/check-rclpy-rerun.sh
# Building needs the network (crates.io); the tests run without it.
# Without feature `learning` the simulator, recorder, `bag play` and `launch` must build on a
# machine with no libtorch: its dependency graph has no tch, and it type-checks (`cargo check`:
# a release build of that feature set would rebuild most dependencies).
if cargo tree -p softmanip --no-default-features -e normal,build --prefix none --locked |
  grep -qE '^(tch|torch-sys) '; then
  echo "softmanip without feature learning still depends on tch" >&2
  exit 1
fi
cargo check -p softmanip --no-default-features --bin softmanip --locked
cargo build --release --workspace --all-targets --locked
scripts/loopback-only cargo test --release --workspace --offline --locked "$@"
# The Slurm test starts a real one-node cluster (scripts/slurm-local.sh), which needs root: run where
# we are root, as on CI; elsewhere say loudly that it did not run (it is reported as ignored).
slurm_test=slurm::an_array_script_runs_a_grid_on_a_real_slurm_and_a_resubmission_skips_it
if [ "$(id -u)" != 0 ]; then
  echo "NOT RUN: $slurm_test needs root" >&2
elif ! command -v slurmctld >/dev/null || ! command -v munged >/dev/null; then
  echo "NOT RUN: $slurm_test needs slurm-wlm and munge, which set-up could not install" >&2
else
  scripts/loopback-only cargo test --release --offline --locked --test integration -- \
    --ignored --exact "$slurm_test"
fi
