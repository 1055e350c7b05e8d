#!/usr/bin/env bash
# The whole test suite on a fresh Debian/Ubuntu machine with Rust and Python 3 (the README's test
# command): set-up, build, then every test inside a loopback-only network namespace, because the
# tests open DDS and DDS discovery multicasts on every interface it finds.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/setup.sh
# Building needs the network (crates.io); the tests run without it.
cargo build --release --workspace --all-targets --locked
scripts/loopback-only cargo test --release --workspace --offline --locked "$@"
