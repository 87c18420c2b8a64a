"""Schemathesis against openapi.yaml on a live server (``python -m app serve`` on a loopback port), with
every check Schemathesis has (``--checks all``: server errors, status codes, content types, response
schemas and headers, negative and positive data, unsupported methods, the stateful checks), configured
by tests/api/schemathesis.toml. Generated requests, malformed ones included, must find nothing. The
server runs the tiny store (every mode can run) with small limits, so the generated uploads stay cheap.

The default run is sized for CI (about 500 cases). The acceptance run asks for at least 1,000:

    TW_SCHEMATHESIS_CASES=1000 .venv/bin/python -m pytest -q -s tests/api/test_api_schemathesis.py
"""

from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from test_api_uvicorn import free_port, wait_http_ready

REPO = Path(__file__).resolve().parents[2]
CONFIG = Path(__file__).resolve().parent / "schemathesis.toml"
#: Generated cases the run must reach. Here Schemathesis makes about 440 (the examples, coverage and
#: stateful phases) plus 10 per unit of --max-examples (the fuzzing phase, 8 operations).
CASES = int(os.environ.get("TW_SCHEMATHESIS_CASES", "300"))


@pytest.mark.slow
def test_generated_requests_find_nothing(tiny_store, tmp_path):
    st = shutil.which("st", path=str(Path(sys.executable).parent))
    if st is None:
        pytest.skip("schemathesis is not installed (pip install -e '.[test]')")
    port = free_port()
    env = dict(os.environ, TW_MODEL_STORE=str(tiny_store), TW_WORKERS="1", TW_THREADS_PER_WORKER="1",
               TW_QUEUE_SIZE="64", TW_MAX_UPLOAD_BYTES="1048576", TW_MAX_PIXELS="262144", TW_LOG_LEVEL="WARNING")
    server = subprocess.Popen([sys.executable, "-m", "app", "serve", "--host", "127.0.0.1", "--port", str(port),
                               "--log-level", "warning"], cwd=REPO, env=env, start_new_session=True)
    try:
        base = f"http://127.0.0.1:{port}"
        wait_http_ready(base)
        max_examples = max(10, (CASES - 400) // 8 + 1)
        run = subprocess.run([st, "--config-file", str(CONFIG), "run", str(REPO / "openapi.yaml"), "--url", base,
                              "--checks", "all", "--max-examples", str(max_examples), "--workers", "1",
                              "--request-timeout", "60", "--seed", "1"],
                             capture_output=True, text=True, timeout=1800, cwd=tmp_path)
        assert run.returncode == 0, run.stdout[-6000:] + run.stderr[-2000:]
        counts = re.search(r"(\d+) generated, (\d+) passed", run.stdout)
        assert counts and counts.group(1) == counts.group(2), run.stdout[-3000:]
        assert int(counts.group(1)) >= CASES, f"only {counts.group(1)} cases generated, {CASES} wanted"
        print(f"schemathesis, every check, --max-examples {max_examples}: {counts.group(0)}")
    finally:
        server.send_signal(signal.SIGTERM)
        assert server.wait(timeout=60) == 0
