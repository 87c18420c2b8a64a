#!/usr/bin/env bash
# Installs (if needed) and serves the API and the demo with the shipped model_store/ and default settings.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
exec .venv/bin/python -m app serve --host "${HOST:-127.0.0.1}" --port "${PORT:-8000}"
