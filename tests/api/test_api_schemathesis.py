"""Schemathesis against openapi.yaml on a live uvicorn server: generated requests, including malformed
ones, never get a 5xx. The server runs the tiny store (every mode can run) with small limits, so the
generated uploads stay cheap."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from test_api_uvicorn import free_port, wait_http_ready

REPO = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_generated_requests_never_get_a_server_error(tiny_store, tmp_path):
    st = shutil.which("st", path=str(Path(sys.executable).parent))
    if st is None:
        pytest.skip("schemathesis is not installed (pip install -e '.[test]')")
    port = free_port()
    env = dict(os.environ, TW_MODEL_STORE=str(tiny_store), TW_WORKERS="1", TW_THREADS_PER_WORKER="1",
               TW_QUEUE_SIZE="64", TW_MAX_UPLOAD_BYTES="1048576", TW_MAX_PIXELS="262144")
    server = subprocess.Popen([sys.executable, "-m", "uvicorn", "app.main:create_app", "--factory", "--host",
                               "127.0.0.1", "--port", str(port), "--log-level", "warning"], cwd=REPO, env=env)
    try:
        base = f"http://127.0.0.1:{port}"
        wait_http_ready(base)
        run = subprocess.run([st, "run", str(REPO / "openapi.yaml"), "--url", base, "--checks",
                              "not_a_server_error", "--max-examples", "15", "--workers", "1",
                              "--request-timeout", "60", "--seed", "1"],
                             capture_output=True, text=True, timeout=900, cwd=tmp_path)
        assert run.returncode == 0, run.stdout[-4000:] + run.stderr[-2000:]
        counts = re.search(r"(\d+) generated, (\d+) passed", run.stdout)
        assert counts and int(counts.group(1)) > 100 and counts.group(1) == counts.group(2), run.stdout[-2000:]
    finally:
        server.terminate()
        server.wait(timeout=60)
