# Sourced by setup.sh and setup-sb3.sh: sets $python to a Python 3.10 (EvoGym 2.0.0's wheel is
# cp310 only), from SOFTMANIP_PYTHON310, PATH or pyenv, or exits with a message saying what to do.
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
