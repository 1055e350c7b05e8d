#!/usr/bin/env bash
# Creates .venv-sb3 (git-ignored) for examples/evogym_source/sb3_rllte.py: Python 3.10 (EvoGym's
# wheel is cp310 only), the pinned requirements-sb3.txt without dependency resolution, and link-time
# stand-ins for the CUDA libraries torch's Python extension links but a CPU run never calls
# (scripts/rllte-cuda-stubs.py, as scripts/setup-rllte.sh does). Safe to rerun.
#   usage: examples/evogym_source/setup-sb3.sh
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../.." && pwd)"
venv="$root/.venv-sb3"
trap 'echo "sb3 setup: failed at line $LINENO: $BASH_COMMAND" >&2' ERR
stamp="$(cat "$here/requirements-sb3.txt" "$root/scripts/rllte-cuda-stubs.py" "$0" "$here/python310.sh" | sha256sum | cut -d' ' -f1)"
if [ -f "$venv/.installed" ] && [ "$(cat "$venv/.installed")" = "$stamp" ]; then
  exit 0
fi
. "$here/python310.sh"
rm -f "$venv/.installed"
"$venv/bin/python" -m pip --version >/dev/null 2>&1 || { rm -rf "$venv"; "$python" -m venv "$venv"; }
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check --no-deps -r "$here/requirements-sb3.txt"
site="$("$venv/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')"
rm -rf "$venv/cuda-stubs"
python3 "$root/scripts/rllte-cuda-stubs.py" "$site/torch/lib" "$venv/cuda-stubs" >/dev/null
cat >"$site/softmanip_cuda_stubs.py" <<'PY'
"""Preloads .venv-sb3/cuda-stubs (scripts/rllte-cuda-stubs.py) so that `import torch` finds them."""
import ctypes
import glob
import os
import sys

for _lib in sorted(glob.glob(os.path.join(sys.prefix, "cuda-stubs", "lib*.so.*"))):
    ctypes.CDLL(_lib, mode=ctypes.RTLD_GLOBAL)
PY
printf 'import softmanip_cuda_stubs\n' >"$site/softmanip-cuda-stubs.pth"
"$venv/bin/python" -c 'import torch, stable_baselines3, evogym; from rllte.xplore.reward import Disagreement'
echo "$stamp" >"$venv/.installed"
echo "sb3 venv ready: $venv/bin/python"
