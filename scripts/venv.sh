#!/usr/bin/env bash
# Create (or refresh) a virtual environment with pinned dependencies and the package
# installed editable, and put it first on PATH. Sourced by scripts/test.sh and
# scripts/main.sh; safe to run again: it reinstalls only when the requirements file,
# setup.py or setup.cfg changed since the last install.
#   GEAR_WHINE_VENV          the venv (default .venv)
#   GEAR_WHINE_REQUIREMENTS  its pins (default requirements.txt, ROS 2 Kilted;
#                            requirements-jazzy.txt for .venv-jazzy, ROS 2 Jazzy)
#   GEAR_WHINE_DEPS_ONLY     1: the pinned dependencies only, not the package (the
#                            editable install writes into the checkout: one at a time)
# Inputs are environment variables, not arguments: a sourced script sees its caller's
# arguments (test.sh's pytest options) as its own.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="${GEAR_WHINE_VENV:-$root/.venv}"
requirements="${GEAR_WHINE_REQUIREMENTS:-$root/requirements.txt}"
python="${PYTHON:-python3}"

if [ ! -x "$venv/bin/python" ]; then
  echo "creating virtual environment $venv" >&2
  "$python" -m venv "$venv"
fi
# git and ruff skip the venv wherever it lies, listed in .gitignore or not.
[ -f "$venv/.gitignore" ] || echo '*' > "$venv/.gitignore"
stamp="$venv/.gear_whine_installed"
want="$(cat "$requirements" "$root/setup.py" "$root/setup.cfg" | sha256sum | cut -d' ' -f1)"
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
  echo "installing pinned dependencies ($requirements) into $venv" >&2
  "$venv/bin/python" -m pip install -q --disable-pip-version-check -r "$requirements"
  if [ "${GEAR_WHINE_DEPS_ONLY:-0}" != 1 ]; then
    # Editable install: the console command gear-whine and `python -m gear_whine_ros`.
    "$venv/bin/python" -m pip install -q --disable-pip-version-check --no-deps --no-build-isolation -e "$root"
    echo "$want" > "$stamp"
  fi
fi
export PATH="$venv/bin:$PATH"
export GEAR_WHINE_VENV="$venv"
