#!/usr/bin/env bash
# Creates .venv and installs the service with pinned dependencies (CPU torch from constraints.txt).
# Usage: scripts/setup.sh [extras], e.g. scripts/setup.sh test
set -euo pipefail
cd "$(dirname "$0")/.."
extras="${1:-}"
if [ ! -x .venv/bin/python ]; then
  python3 -m venv .venv
fi
. .venv/bin/activate
python -m pip install -q --upgrade pip
if [ -n "$extras" ]; then
  python -m pip install -q -c constraints.txt -e ".[$extras]"
else
  python -m pip install -q -c constraints.txt -e .
fi
