#!/usr/bin/env bash
# Installs (if needed) everything the tests need on a fresh machine and runs the whole test suite.
# Extra arguments go to pytest, e.g. scripts/test.sh -m "not browser and not ray".
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh test
exec .venv/bin/python -m pytest -q "$@"
