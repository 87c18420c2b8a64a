"""Over real TCP with uvicorn on a loopback port, for what the ASGI transport cannot show: the upload
limit enforced while the body is still streaming, and the factory command line. The store here has one
model whose weights were tampered with, so /v1/models and the modes show it refused."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import httpx
import pytest
import uvicorn

from app.main import create_app
from app.settings import Settings
from helpers import assert_problem, files

LIMIT = 256 * 1024
REPO = Path(__file__).resolve().parents[2]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_http_ready(base: str, timeout_s: float = 180) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            if httpx.get(base + "/readyz", timeout=5).status_code == 200:
                return
        except httpx.TransportError:
            pass
        time.sleep(0.2)
    raise AssertionError(f"{base} not ready after {timeout_s} s")


@pytest.fixture(scope="module")
def tampered_store(tmp_path_factory, tiny_store: Path) -> Path:
    import shutil

    store = tmp_path_factory.mktemp("tampered_store")
    for name in ("mt-tw-smnet", "shg-fusion"):
        shutil.copytree(tiny_store / name, store / name)
    weights = store / "shg-fusion" / "0.0.0-test" / "model.safetensors"
    data = bytearray(weights.read_bytes())
    data[-1] ^= 0xFF
    weights.write_bytes(bytes(data))
    return store


@pytest.fixture(scope="module")
def server(tampered_store: Path):
    port = free_port()
    app = create_app(Settings(model_store=tampered_store, workers=1, threads_per_worker=1,
                              max_upload_bytes=LIMIT))
    srv = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port, log_level="warning"))
    t = threading.Thread(target=srv.run, daemon=True)
    t.start()
    base = f"http://127.0.0.1:{port}"
    wait_http_ready(base)
    yield base, port
    srv.should_exit = True
    t.join(60)
    assert not t.is_alive()


def raw_request(port: int, head: bytes, body_chunks=(), read_timeout: float = 20) -> bytes:
    """Sends the head and the chunks (no terminating chunk: the body never completes), then reads
    whatever the server answers until it closes the connection or the timeout passes."""
    with socket.create_connection(("127.0.0.1", port)) as s:
        s.sendall(head)
        for chunk in body_chunks:
            try:
                s.sendall(b"%x\r\n%s\r\n" % (len(chunk), chunk))
            except (BrokenPipeError, ConnectionResetError):
                break
        s.settimeout(read_timeout)
        data = b""
        try:
            while True:
                part = s.recv(65536)
                if not part:
                    break
                data += part
        except (socket.timeout, ConnectionResetError):
            pass
        return data


def test_streamed_body_over_the_limit_is_refused_before_it_ends(server):
    _, port = server
    head = (b"POST /v1/disparity HTTP/1.1\r\nHost: test\r\nTransfer-Encoding: chunked\r\n"
            b"Content-Type: multipart/form-data; boundary=XyZ\r\n\r\n")
    part = (b'--XyZ\r\nContent-Disposition: form-data; name="wide"; filename="w.png"\r\n'
            b"Content-Type: image/png\r\n\r\n")
    chunks = [part] + [b"\x00" * 65536] * 5  # 320 KiB, over the 256 KiB limit, and the body never ends
    t0 = time.monotonic()
    answer = raw_request(port, head, chunks)
    assert answer.startswith(b"HTTP/1.1 413"), answer[:200]
    assert time.monotonic() - t0 < 15  # answered, not waiting for the rest of the body
    body = json.loads(answer.split(b"\r\n\r\n", 1)[1])
    assert body["status"] == 413 and "while streaming" in body["detail"]
    assert b"x-request-id:" in answer.lower()


def test_declared_length_over_the_limit_is_refused_at_once(server):
    _, port = server
    head = (b"POST /v1/disparity HTTP/1.1\r\nHost: test\r\nContent-Length: 1000000000\r\n"
            b"Content-Type: multipart/form-data; boundary=XyZ\r\n\r\n")
    answer = raw_request(port, head)
    assert answer.startswith(b"HTTP/1.1 413"), answer[:200]
    assert b"1000000000 bytes" in answer


def test_over_the_limit_with_httpx(server, pair):
    base, _ = server
    big = pair.png("wide") + b"\x00" * LIMIT
    r = httpx.post(base + "/v1/disparity", files=files(wide=big, tele=pair.png("tele")), timeout=30)
    assert_problem(r, 413, "limit")


def test_a_normal_request_over_tcp(server, pair):
    base, _ = server
    payload = files(pair)
    assert sum(len(v[1]) for v in payload.values()) < LIMIT
    r = httpx.post(base + "/v1/disparity?mode=prop&stereo=classical&format=json", files=payload, timeout=60)
    assert r.status_code == 200, r.text
    assert r.json()["width"] == pair.wide.shape[1]


def test_tampered_model_is_refused_and_named(server, pair):
    base, _ = server
    models = {m["name"]: m for m in httpx.get(base + "/v1/models").json()["models"]}
    assert models["mt-tw-smnet"]["loaded"] is True
    assert models["shg-fusion"]["loaded"] is False and "sha256" in models["shg-fusion"]["error"]
    modes = {m["name"]: m for m in httpx.get(base + "/v1/fusion-modes").json()["modes"]}
    assert modes["ds"]["available"] is True
    assert modes["shg"]["available"] is False and "shg-fusion" in modes["shg"]["reason"]
    r = httpx.post(base + "/v1/disparity?mode=full&stereo=learned", files=files(pair), timeout=60)
    assert_problem(r, 409, "shg-fusion", "rgbd-shg-sidenet")


def test_uvicorn_factory_command(empty_store: Path):
    """`uvicorn app.main:create_app --factory` starts, serves and stops on SIGTERM."""
    port = free_port()
    env = {**os.environ, "TW_MODEL_STORE": str(empty_store), "TW_WORKERS": "1", "TW_THREADS_PER_WORKER": "1"}
    proc = subprocess.Popen([sys.executable, "-m", "uvicorn", "app.main:create_app", "--factory",
                             "--host", "127.0.0.1", "--port", str(port)], cwd=REPO, env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        wait_http_ready(f"http://127.0.0.1:{port}")
        r = httpx.get(f"http://127.0.0.1:{port}/v1/fusion-modes")
        assert r.status_code == 200 and r.json()["default"] == "prop"
    finally:
        proc.terminate()
        _, err = proc.communicate(timeout=60)
    # uvicorn re-raises SIGTERM after a graceful shutdown, so -SIGTERM is a clean exit too.
    assert proc.returncode in (0, -signal.SIGTERM), err.decode()[-2000:]
    assert b"worker pool stopped" in err and b"Application shutdown complete" in err
