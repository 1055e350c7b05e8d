#!/usr/bin/env bash
# Creates .venv-evogym (git-ignored) for the EvoGym state source: Python 3.10 (EvoGym 2.0.0 ships a
# cp310 wheel only) from pyenv or PATH, and the pinned packages of requirements.txt. Safe to rerun:
# the stamp is written last.   usage: examples/evogym_source/setup.sh
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../.." && pwd)"
venv="$root/.venv-evogym"
trap 'echo "evogym setup: failed at line $LINENO: $BASH_COMMAND" >&2' ERR
stamp="$(sha256sum "$here/requirements.txt" | cut -d' ' -f1)"
if [ -f "$venv/.installed" ] && [ "$(cat "$venv/.installed")" = "$stamp" ]; then
  exit 0
fi
python=""
for candidate in "${SOFTMANIP_PYTHON310:-}" python3.10 "$HOME"/.pyenv/versions/3.10*/bin/python3.10; do
  # A pyenv shim exists for every version it knows but runs only the selected one: try it.
  if [ -n "$candidate" ] && "$candidate" -c 'import sys; assert sys.version_info[:2] == (3, 10)' 2>/dev/null; then
    python="$candidate"
    break
  fi
done
if [ -z "$python" ]; then
  echo "evogym setup: no Python 3.10 (EvoGym 2.0.0's wheel is cp310 only): install it (e.g. pyenv install 3.10) or set SOFTMANIP_PYTHON310" >&2
  exit 1
fi
rm -f "$venv/.installed"
"$venv/bin/python" -m pip --version >/dev/null 2>&1 || { rm -rf "$venv"; "$python" -m venv "$venv"; }
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check -r "$here/requirements.txt"
"$venv/bin/python" -c 'import evogym, cyclonedds, matplotlib'
echo "$stamp" >"$venv/.installed"
echo "evogym venv ready: $venv/bin/python"
