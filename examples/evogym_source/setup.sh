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
. "$here/python310.sh"
rm -f "$venv/.installed"
"$venv/bin/python" -m pip --version >/dev/null 2>&1 || { rm -rf "$venv"; "$python" -m venv "$venv"; }
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check -r "$here/requirements.txt"
"$venv/bin/python" -c 'import evogym, cyclonedds, matplotlib'
echo "$stamp" >"$venv/.installed"
echo "evogym venv ready: $venv/bin/python"
