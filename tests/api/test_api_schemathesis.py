"""Schemathesis against openapi.yaml on a live server (``python -m app serve`` on a loopback port), with
every check Schemathesis has (``--checks all``: server errors, status codes, content types, response
schemas and headers, negative and positive data, unsupported methods, the stateful checks), configured
by tests/api/schemathesis.toml. Generated requests, malformed ones included, must find nothing. The
server runs the tiny store (every mode can run) with small limits, so the generated uploads stay cheap.

It runs twice: on a server without credentials (management answers 403, so the default mode never
changes; everything else is open) and on one with an operator token and a client key, which
Schemathesis sends as the document's security schemes say (``auth.openapi``): the key on inference and
the catalogue, the token on management (there the default mode may change: the server is this run's
own). With the token its ``ignored_auth`` check also sends management requests without it, and with a
wrong one, and wants them refused.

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


#: The run without credentials. Management is closed: PUT /v1/fusion-modes/default answers 403 to any
#: request, so a valid body gets 403 too, and a request without Authorization gets that 403, not the
#: 401 that Schemathesis's missing_required_header check asks of a missing Authorization header. That
#: check is left out of this run (the command line's --checks all would override a per-operation
#: `enabled = false`); it has nothing else to check here, since the other operations' credentials are
#: optional and they have no required header.
OPEN = """
[[operations]]
include-path = "/v1/fusion-modes/default"
checks.positive_data_acceptance.expected-statuses = ["2xx", "403", "409", "413", "415", "422"]
"""
OPEN_ARGS = ["--exclude-checks", "missing_required_header"]
#: The run with credentials: the server's settings, and Schemathesis's auth per security scheme.
CREDENTIALS = {"TW_ADMIN_TOKEN": "schemathesis-operator-token-5d1c", "TW_API_KEYS": "schemathesis-client-key-9e2f"}
AUTH = f"""
[auth.openapi.AdminToken]
bearer = "{CREDENTIALS['TW_ADMIN_TOKEN']}"

[auth.openapi.ApiKey]
api_key = "{CREDENTIALS['TW_API_KEYS']}"
"""


@pytest.mark.slow
@pytest.mark.parametrize("access", ["open", "credentials"])
def test_generated_requests_find_nothing(tiny_store, tmp_path, access):
    st = shutil.which("st", path=str(Path(sys.executable).parent))
    if st is None:
        pytest.skip("schemathesis is not installed (pip install -e '.[test]')")
    port = free_port()
    env = {k: v for k, v in os.environ.items() if not k.startswith("TW_")}  # no credentials but these
    env.update(TW_MODEL_STORE=str(tiny_store), TW_WORKERS="1", TW_THREADS_PER_WORKER="1", TW_QUEUE_SIZE="64",
               TW_MAX_UPLOAD_BYTES="1048576", TW_MAX_PIXELS="262144", TW_LOG_LEVEL="WARNING")
    if access == "credentials":
        env.update(CREDENTIALS)
    config = tmp_path / "schemathesis.toml"
    config.write_text(CONFIG.read_text() + (AUTH if access == "credentials" else OPEN))
    server = subprocess.Popen([sys.executable, "-m", "app", "serve", "--host", "127.0.0.1", "--port", str(port),
                               "--log-level", "warning"], cwd=REPO, env=env, start_new_session=True)
    try:
        base = f"http://127.0.0.1:{port}"
        wait_http_ready(base)
        max_examples = max(10, (CASES - 400) // 8 + 1)
        run = subprocess.run([st, "--config-file", str(config), "run", str(REPO / "openapi.yaml"), "--url", base,
                              "--checks", "all", "--max-examples", str(max_examples), "--workers", "1",
                              "--request-timeout", "60", "--seed", "1", *([] if access == "credentials" else OPEN_ARGS)],
                             capture_output=True, text=True, timeout=1800, cwd=tmp_path)
        assert run.returncode == 0, run.stdout[-6000:] + run.stderr[-2000:]
        counts = re.search(r"(\d+) generated, (\d+) passed", run.stdout)
        assert counts and counts.group(1) == counts.group(2), run.stdout[-3000:]
        assert int(counts.group(1)) >= CASES, f"only {counts.group(1)} cases generated, {CASES} wanted"
        print(f"schemathesis ({access}), every check, --max-examples {max_examples}: {counts.group(0)}")
    finally:
        server.send_signal(signal.SIGTERM)
        assert server.wait(timeout=60) == 0
