#!/usr/bin/env bash
# Creates the virtual environment for the finite-element reference and installs the pins.
# The environment goes to $FE_VENV when set, else tools/fe/.venv.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
venv="${FE_VENV:-$here/.venv}"
py="${PYTHON:-python3}"
if ! "$py" -c 'import ensurepip, venv' >/dev/null 2>&1; then
    if command -v apt-get >/dev/null 2>&1 && [ "$(id -u)" = 0 ]; then
        echo "install.sh: python3-venv missing; installing it with apt-get" >&2
        apt-get update -qq && apt-get install -y -qq python3-venv >/dev/null
    else
        echo "install.sh: Python's venv module (Debian: python3-venv) is missing" >&2
        exit 1
    fi
fi
if [ ! -x "$venv/bin/python" ]; then
    "$py" -m venv "$venv"
fi
if ! "$venv/bin/python" - "$here/requirements.txt" <<'PY' >/dev/null 2>&1
import sys
from importlib.metadata import version
for line in open(sys.argv[1]):
    line = line.strip()
    if line and not line.startswith("#"):
        name, pin = line.split("==")
        assert version(name) == pin, name
PY
then
    "$venv/bin/python" -m pip install --quiet --disable-pip-version-check -r "$here/requirements.txt"
fi
echo "$venv"
