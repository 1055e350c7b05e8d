#!/usr/bin/env bash
# Installs the CPU side of libtorch 2.13.0 for tch 0.26 into .venv-torch/ and links it as .libtorch.
# Only three wheels, without dependencies: the registry ships torch 2.13 for Linux x86_64 as a CUDA build
# only, and libtorch_cpu.so NEEDs libcudart.so.13 and libcupti.so.13, which it finds through its own
# $ORIGIN rpath in the two small nvidia wheels. Idempotent; .ci/run calls it before cargo.
set -euo pipefail
trap 'echo "setup-libtorch: failed at line $LINENO: $BASH_COMMAND" >&2' ERR
cd "$(dirname "$0")/.."
if [ ! -e .libtorch/lib/libtorch_cpu.so ]; then
  python3 -m venv .venv-torch
  .venv-torch/bin/pip install --quiet --no-deps --require-hashes -r scripts/libtorch-requirements.txt
  site=$(.venv-torch/bin/python -c 'import os,sysconfig; print(os.path.relpath(sysconfig.get_paths()["purelib"]))')
  ln -sfn "$site/torch" .libtorch
fi
test -e .libtorch/lib/libtorch_cpu.so
