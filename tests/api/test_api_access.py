"""Who may call what (app/api/security.py), through real HTTP: a server started with no credentials
(management closed, the rest open), one started with the operator token and client keys from the
environment (every route's answer with none, wrong and right credentials, and logs that never show a
secret), the shared ``tiny`` app (operator token only) and the settings that are refused at start-up."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

import httpx
import pytest
from pydantic import ValidationError

from app.main import create_app
from app.settings import Settings
from helpers import assert_problem, files
from test_api_uvicorn import free_port, wait_http_ready

REPO = Path(__file__).resolve().parents[2]
TOKEN = "operator-3f9c1d7e5b2a4c6e8d0f"
KEY_ENV = "client-env-7a1b2c3d4e5f60718293"
KEY_FILE = "client-file-0a9b8c7d6e5f4a3b2c1d"
WRONG = "not-a-key-5e4d3c2b1a0f9e8d7c6b"
SECRETS = (TOKEN, KEY_ENV, KEY_FILE, WRONG)
CLIENT_ROUTES = [("POST", "/v1/disparity"), ("POST", "/disparity"), ("POST", "/v1/bokeh"), ("POST", "/bokeh"),
                 ("GET", "/v1/fusion-modes"), ("GET", "/fusion-modes"), ("GET", "/v1/models"), ("GET", "/models")]
OPEN_ROUTES = ["/healthz", "/readyz", "/metrics", "/", "/static/app.js", "/openapi.json"]
PUT_PATHS = ["/v1/fusion-modes/default", "/fusion-modes/default"]
PROP = "mode=prop&stereo=classical"


def _request(client: httpx.Client, method: str, path: str, pair, headers: dict | None = None) -> httpx.Response:
    """A valid request of the route: only the credentials decide the answer."""
    if path.endswith("disparity"):
        return client.post(f"{path}?{PROP}&format=json", files=files(pair), headers=headers)
    if path.endswith("bokeh"):
        return client.post(f"{path}?{PROP}&focus_x=10&focus_y=10", files=files(pair), headers=headers)
    return client.request(method, path, headers=headers)


@contextmanager
def serve(tmp_path: Path, store: Path, **env: str) -> Iterator[tuple[httpx.Client, Path]]:
    """``python -m app serve`` on a loopback port with ``env`` (and no other TW_ variable), a client for it
    and, once it has stopped, its whole output (stdout and stderr) in the yielded file."""
    port = free_port()
    log = tmp_path / f"server-{port}.log"
    environ = {k: v for k, v in os.environ.items() if not k.startswith("TW_")}
    environ.update(TW_MODEL_STORE=str(store), TW_WORKERS="1", TW_THREADS_PER_WORKER="1", TW_WARMUP="false",
                   TW_LOG_LEVEL="INFO", **env)
    with log.open("wb") as out:
        server = subprocess.Popen([sys.executable, "-m", "app", "serve", "--host", "127.0.0.1", "--port", str(port),
                                   "--log-level", "info"], cwd=REPO, env=environ, stdout=out, stderr=subprocess.STDOUT,
                                  start_new_session=True)
    try:
        base = f"http://127.0.0.1:{port}"
        wait_http_ready(base)
        with httpx.Client(base_url=base, timeout=60) as client:
            yield client, log
    finally:
        server.send_signal(signal.SIGTERM)
        assert server.wait(timeout=60) == 0, log.read_text()[-3000:]


def _challenge(r: httpx.Response, invalid: bool) -> None:
    challenge = r.headers.get("www-authenticate", "")
    assert challenge.startswith("Bearer realm="), challenge
    assert ('error="invalid_token"' in challenge) is invalid, challenge


# -- no credentials configured: management closed, everything else open ------------------------------
def test_server_without_credentials_closes_management_only(tmp_path, empty_store, pair):
    with serve(tmp_path, empty_store) as (client, _):
        for path in PUT_PATHS:
            for headers in ({}, {"Authorization": f"Bearer {TOKEN}"}):
                r = client.put(path, json={"mode": "prop"}, headers=headers)
                body = assert_problem(r, 403, "TW_ADMIN_TOKEN", "Authorization: Bearer")
                assert body["type"].endswith("/management-disabled") and "www-authenticate" not in r.headers
        assert client.get("/v1/fusion-modes").json()["default"] == "prop"  # unchanged (the empty store's)
        for method, path in CLIENT_ROUTES:
            r = _request(client, method, path, pair)
            assert r.status_code == 200, (path, r.text)
        for path in OPEN_ROUTES:
            assert client.get(path).status_code == 200, path


# -- the operator token and client keys from the environment --------------------------------------------
@pytest.fixture(scope="module")
def guarded(tmp_path_factory, empty_store) -> Iterator[tuple[httpx.Client, Path]]:
    tmp = tmp_path_factory.mktemp("guarded")
    keys = tmp / "keys.txt"
    keys.write_text(f"# one key a line\n\n{KEY_FILE}\n")
    with serve(tmp, empty_store, TW_ADMIN_TOKEN=TOKEN, TW_API_KEYS=f"{KEY_ENV}, spare-key-for-rotation",
               TW_API_KEYS_FILE=str(keys)) as served:
        yield served


@pytest.mark.parametrize("method,path", CLIENT_ROUTES)
def test_client_routes_refuse_a_missing_or_unknown_key(guarded, pair, method, path):
    client, _ = guarded
    r = _request(client, method, path, pair)
    assert_problem(r, 401, "X-API-Key", "Authorization: Bearer")
    _challenge(r, invalid=False)
    for headers in ({"X-API-Key": WRONG}, {"Authorization": f"Bearer {WRONG}"}, {"X-API-Key": ""},
                    {"Authorization": f"Bearer {TOKEN}"}, {"Authorization": f"Basic {KEY_ENV}"}):
        r = _request(client, method, path, pair, headers)
        assert r.status_code == 401, (headers, r.text)
        assert r.headers["content-type"].startswith("application/problem+json")
        assert "www-authenticate" in r.headers


@pytest.mark.parametrize("method,path", CLIENT_ROUTES)
def test_client_routes_take_a_key_as_header_or_bearer(guarded, pair, method, path):
    client, _ = guarded
    for headers in ({"X-API-Key": KEY_ENV}, {"Authorization": f"Bearer {KEY_FILE}"},
                    {"authorization": f"bearer {KEY_ENV}"},
                    {"X-API-Key": WRONG, "Authorization": f"Bearer {KEY_FILE}"}):
        r = _request(client, method, path, pair, headers)
        assert r.status_code == 200, (headers, r.text)


def test_credentials_are_checked_before_the_body_is_read(guarded):
    client, _ = guarded
    r = client.post("/v1/disparity?mode=nonsense", content=b"not multipart at all",
                    headers={"content-type": "multipart/form-data"})
    assert_problem(r, 401, "X-API-Key")  # not the 422 the body and the mode would get
    r = client.put("/v1/fusion-modes/default", content=b"\x80 not json", headers={"content-type": "application/json"})
    assert_problem(r, 401, "operator token")


def test_probes_metrics_and_the_page_stay_open(guarded):
    client, _ = guarded
    for path in OPEN_ROUTES:
        assert client.get(path).status_code == 200, path


@pytest.mark.parametrize("path", PUT_PATHS)
def test_management_takes_the_operator_token_only(guarded, path):
    client, _ = guarded
    r = client.put(path, json={"mode": "prop"})
    assert_problem(r, 401, "Authorization: Bearer")
    _challenge(r, invalid=False)
    for headers in ({"Authorization": f"Bearer {WRONG}"}, {"Authorization": f"Bearer {KEY_ENV}"},
                    {"Authorization": f"Bearer {TOKEN}x"}):
        r = assert_problem(client.put(path, json={"mode": "prop"}, headers=headers), 401, "operator token")
    _challenge(client.put(path, json={"mode": "prop"}, headers={"Authorization": f"Bearer {WRONG}"}), invalid=True)
    for headers in ({"X-API-Key": TOKEN}, {"Authorization": f"Basic {TOKEN}"}):  # a bearer token, nothing else
        assert client.put(path, json={"mode": "prop"}, headers=headers).status_code == 401, headers
    assert client.get("/v1/fusion-modes", headers={"X-API-Key": KEY_ENV}).json()["default"] == "prop"
    r = client.put(path, json={"mode": "sm"}, headers={"Authorization": f"Bearer {TOKEN}"})
    assert r.status_code == 200 and r.json() == {"default": "sm"}, r.text
    try:
        assert client.get("/v1/fusion-modes", headers={"X-API-Key": KEY_ENV}).json()["default"] == "sm"
    finally:
        r = client.put(path, json={"mode": "prop"}, headers={"Authorization": f"Bearer {TOKEN}"})
        assert r.status_code == 200


def test_logs_never_show_a_secret(guarded, pair):
    """Every request above (and these, which send each secret where it does not belong) is in the access log
    and the JSON log with its status; none of the secrets is, anywhere in the server's output."""
    client, log = guarded
    for secret in SECRETS:
        for headers in ({"X-API-Key": secret}, {"Authorization": f"Bearer {secret}"}):
            client.put("/v1/fusion-modes/default", json={"mode": "prop"}, headers=headers)
            client.get("/v1/models", headers=headers)
            client.post("/v1/disparity?format=json", files=files(pair), headers=headers)
    client.get("/readyz")
    text = log.read_text()
    lines = [json.loads(line) for line in text.splitlines() if line.startswith("{")]
    access = [line for line in lines if line.get("event") == "request"]
    statuses = {(line["method"], line["path"], line["status"]) for line in access}
    assert {("PUT", "/v1/fusion-modes/default", 401), ("PUT", "/v1/fusion-modes/default", 200),
            ("GET", "/v1/models", 401), ("GET", "/v1/models", 200)} <= statuses, statuses
    assert any("management needs the operator token" in line["msg"] and "3 API keys" in line["msg"] for line in lines)
    assert '"GET /v1/models HTTP/1.1" 401' in text, "uvicorn's access log is on"
    for secret in SECRETS:
        assert secret not in text, f"a secret is in the server's output:\n{text[-3000:]}"


# -- the operator token alone (the shared tiny app): management guarded, the rest open ------------------
@pytest.mark.anyio
async def test_token_only_guards_management_and_nothing_else(tiny, pair):
    r = await tiny.put("/v1/fusion-modes/default", json={"mode": "prop"})
    assert_problem(r, 401, "operator token")
    r = await tiny.post(f"/v1/disparity?{PROP}&format=json", files=files(pair))
    assert r.status_code == 200, r.text
    assert (await tiny.get("/v1/models")).status_code == 200


@pytest.mark.anyio
async def test_keys_only_leave_management_closed(empty_store):
    """Client keys open nothing for management: 403 still, even with a key as the bearer token. (The app
    is not started: a refusal is decided before the route would reach the service.)"""
    app = create_app(Settings(model_store=empty_store, api_keys=KEY_ENV))
    async with httpx.AsyncClient(transport=httpx.ASGITransport(app=app), base_url="http://testserver") as client:
        r = await client.put("/v1/fusion-modes/default", json={"mode": "prop"},
                             headers={"Authorization": f"Bearer {KEY_ENV}"})
        assert_problem(r, 403, "TW_ADMIN_TOKEN")
        assert_problem(await client.get("/v1/models"), 401, "X-API-Key")


# -- settings refused at start-up ------------------------------------------------------------------------
@pytest.mark.parametrize("kwargs,needle", [
    ({"admin_token": ""}, "TW_ADMIN_TOKEN is empty"),
    ({"admin_token": "   "}, "TW_ADMIN_TOKEN is empty"),
    ({"admin_token": f"{TOKEN} x"}, "printable ASCII"),
    ({"api_keys": ""}, "TW_API_KEYS is empty"),
    ({"api_keys": f"{KEY_ENV},,{KEY_FILE}"}, "key 2 of 3 is empty"),
    ({"api_keys": f"{KEY_ENV},"}, "key 2 of 2 is empty"),
    ({"api_keys": [KEY_ENV, " "]}, "key 2 of 2 is empty"),
    ({"api_keys": f"{KEY_ENV}\u00e9"}, "printable ASCII"),
    ({"api_keys_file": "/no/such/keys.txt"}, "is not a file"),
    ({"api_keys_file": ""}, "TW_API_KEYS_FILE is empty"),
    ({"admin_token": TOKEN, "api_keys": f"{KEY_ENV},{TOKEN}"}, "also a client API key"),
])
def test_unusable_secrets_are_refused_without_repeating_them(kwargs, needle):
    with pytest.raises(ValidationError) as e:
        Settings(**kwargs)
    assert needle in str(e.value)
    for secret in (TOKEN, KEY_ENV, KEY_FILE):
        assert secret not in str(e.value) and secret not in repr(e.value)


def test_a_keys_file_without_keys_is_refused(tmp_path):
    empty = tmp_path / "keys.txt"
    empty.write_text("# no key yet\n\n")
    with pytest.raises(ValidationError, match="holds no key"):
        Settings(api_keys_file=empty)
    empty.write_text(f"{KEY_FILE}\nbad key\n")
    with pytest.raises(ValidationError, match="line 2") as e:
        Settings(api_keys_file=empty)
    assert KEY_FILE not in str(e.value)


def test_keys_from_the_environment_and_a_file(monkeypatch, tmp_path):
    keys = tmp_path / "keys.txt"
    keys.write_text(f"  {KEY_FILE}  \n# a comment\n\n{KEY_ENV}\n")
    monkeypatch.setenv("TW_API_KEYS", f" {KEY_ENV} ,{WRONG}")
    monkeypatch.setenv("TW_API_KEYS_FILE", str(keys))
    monkeypatch.setenv("TW_ADMIN_TOKEN", TOKEN)
    s = Settings()
    assert s.client_keys == (KEY_ENV, WRONG, KEY_FILE)
    assert s.admin_token is not None and s.admin_token.get_secret_value() == TOKEN
    for secret in SECRETS:
        assert secret not in repr(s) and secret not in str(s)
    for name in ("TW_API_KEYS", "TW_API_KEYS_FILE", "TW_ADMIN_TOKEN"):
        monkeypatch.delenv(name)
    s = Settings()
    assert s.client_keys == () and s.admin_token is None
