#!/usr/bin/env bash
# Creates .venv-rllte (git-ignored): rllte-core 1.0.1 and what its import chain needs, pinned and
# hashed in scripts/rllte-requirements.txt, for the cross-check of our intrinsic-reward modules
# against rllte itself (tests/integration/rllte.rs runs tests/peers/rllte_crosscheck.py with it).
# torch is the 2.13.0 of .venv-torch (scripts/setup-libtorch.sh), reached through a .pth file, with
# link-time stand-ins for the CUDA libraries a CPU run never calls (scripts/rllte-cuda-stubs.py).
# Safe to rerun after any interruption: the stamp is written last, and a rerun with a matching stamp
# only checks it.   usage: scripts/setup-rllte.sh   then: .venv-rllte/bin/python
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
venv="$root/.venv-rllte"
step="starting"
trap 'echo "setup-rllte: failed while $step (line $LINENO: $BASH_COMMAND)" >&2' ERR

step="setting up torch in .venv-torch (scripts/setup-libtorch.sh)"
bash "$root/scripts/setup-libtorch.sh"
torch_site="$(cd "$root/.venv-torch" && ./bin/python -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')"
step="computing the stamp"
stamp="$(cat "$root/scripts/rllte-requirements.txt" "$root/scripts/rllte-cuda-stubs.py" "$root/scripts/setup-rllte.sh" |
  sha256sum | cut -d' ' -f1) $torch_site"
if [ -f "$venv/.installed" ] && [ "$(cat "$venv/.installed")" = "$stamp" ]; then
  exit 0
fi
rm -f "$venv/.installed"

step="creating the venv $venv"
# A venv left half-made by an interrupted `python3 -m venv` (no working pip) is made again.
if ! "$venv/bin/python" -m pip --version >/dev/null 2>&1; then
  rm -rf "$venv"
  python3 -m venv "$venv"
fi
site="$("$venv/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')"

step="installing scripts/rllte-requirements.txt (pip, no dependencies, hashes required)"
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check --no-deps --require-hashes \
  -r "$root/scripts/rllte-requirements.txt"

step="building the CUDA stand-ins (scripts/rllte-cuda-stubs.py)"
rm -rf "$venv/cuda-stubs.tmp"
python3 "$root/scripts/rllte-cuda-stubs.py" "$torch_site/torch/lib" "$venv/cuda-stubs.tmp" >/dev/null
rm -rf "$venv/cuda-stubs"
mv "$venv/cuda-stubs.tmp" "$venv/cuda-stubs"

step="linking torch from .venv-torch into the venv"
cat >"$site/softmanip_cuda_stubs.py" <<'EOF'
"""Preloads .venv-rllte/cuda-stubs (scripts/rllte-cuda-stubs.py) so that `import torch` finds them."""
import ctypes
import glob
import os
import sys

for _lib in sorted(glob.glob(os.path.join(sys.prefix, "cuda-stubs", "lib*.so.*"))):
    ctypes.CDLL(_lib, mode=ctypes.RTLD_GLOBAL)
EOF
printf '%s\n' "$torch_site" >"$site/softmanip-torch.pth"
printf 'import softmanip_cuda_stubs\n' >"$site/softmanip-cuda-stubs.pth"

step="checking that torch and rllte import"
"$venv/bin/python" - <<'EOF'
import torch
from rllte.xplore.reward import E3B, NGU, RND, Disagreement, PseudoCounts  # noqa: F401
assert torch.__version__.startswith("2.13.0"), torch.__version__
assert not torch.cuda.is_available()
m = torch.nn.Linear(3, 2)
opt = torch.optim.Adam(m.parameters(), lr=1e-3)
m(torch.ones(4, 3)).pow(2).mean().backward()
opt.step()
EOF
echo "$stamp" >"$venv/.installed"
echo "rllte venv ready: $venv/bin/python"
