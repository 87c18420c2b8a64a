#!/usr/bin/env bash
# Installs (if needed) everything the tests need on a fresh machine and runs the whole test suite.
# Extra arguments go to pytest, e.g. scripts/test.sh -m "not browser and not ray".
# The browser tests need Debian's chromium (apt-get install chromium); without it they are skipped.
# The onnx extra brings ONNX Runtime and the exporter for the ONNX parity tests (tests/inference/test_onnx_parity.py).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh "${TW_TEST_EXTRAS:-test,ray,onnx}"
exec .venv/bin/python -m pytest -q "$@"
