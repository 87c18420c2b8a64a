"""Who may call what, on Ray Serve: ``python -m app serve --engine ray`` started with the operator token
and a client key in its environment (TW_ADMIN_TOKEN, TW_API_KEYS), which its replicas inherit; the
ingress builds its app with :func:`app.main.create_app`, so the guards are the single-machine ones
(tests/api/test_api_access.py has every case; this checks the same answers through Serve's proxy).
One Ray instance for all of it: each start costs tens of seconds. The server without credentials is
tests/deploy/test_ray_serve.py's (management 403 there)."""

from __future__ import annotations

import signal

import httpx
import pytest

pytest.importorskip("ray.serve", reason="Ray Serve is the optional extra: pip install -c constraints.txt -e '.[ray]'")

from test_ray_lifecycle import PROBLEM, URL, ray_server  # noqa: E402

pytestmark = pytest.mark.ray

TOKEN = "ray-operator-token-8c2d4e6f"
KEY = "ray-client-key-1a3b5c7d"


def test_token_and_keys_on_ray(pair):
    files = {"wide": ("wide.png", pair.png("wide"), "image/png"), "tele": ("tele.png", pair.png("tele"), "image/png")}
    with ray_server(TW_ADMIN_TOKEN=TOKEN, TW_API_KEYS=KEY) as (proc, base), httpx.Client(base_url=base,
                                                                                           timeout=120) as client:
        for path in ("/healthz", "/readyz", "/metrics"):
            assert client.get(path).status_code == 200, path

        # Inference and the catalogue: 401 without a key or with a wrong one, 200 with it.
        for headers in ({}, {"X-API-Key": "wrong"}, {"Authorization": f"Bearer {TOKEN}"}):
            r = client.post(URL, files=files, headers=headers)
            assert r.status_code == 401 and r.headers["content-type"].startswith(PROBLEM), (headers, r.text)
            assert r.headers["www-authenticate"].startswith("Bearer"), headers
            assert client.get("/v1/fusion-modes", headers=headers).status_code == 401
        for headers in ({"X-API-Key": KEY}, {"Authorization": f"Bearer {KEY}"}):
            r = client.post(URL, files=files, headers=headers)
            assert r.status_code == 200, r.text
            assert client.get("/fusion-modes", headers=headers).status_code == 200
        r = client.post("/v1/disparity?mode=nonsense", content=b"not multipart",
                        headers={"content-type": "multipart/form-data"})
        assert r.status_code == 401, "credentials are checked before the body, as on one machine"

        # Management: 401 without the token, with a wrong one or with a client key; 200 with the token.
        for headers in ({}, {"Authorization": "Bearer wrong"}, {"Authorization": f"Bearer {KEY}"},
                        {"X-API-Key": TOKEN}):
            r = client.put("/v1/fusion-modes/default", json={"mode": "prop"}, headers=headers)
            assert r.status_code == 401 and r.headers["www-authenticate"].startswith("Bearer"), (headers, r.text)
            assert r.json()["type"].endswith("/unauthorized")
        admin = {"Authorization": f"Bearer {TOKEN}"}
        for path in ("/v1/fusion-modes/default", "/fusion-modes/default"):
            r = client.put(path, json={"mode": "prop"}, headers=admin)
            assert r.status_code == 200 and r.json() == {"default": "prop"}, r.text

        proc.send_signal(signal.SIGTERM)
        assert proc.wait(60) == 0
