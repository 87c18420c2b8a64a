"""Small helpers for the API tests: multipart bodies and problem+json checks."""

from __future__ import annotations

import httpx

PROBLEM = "application/problem+json"
#: The operator token of the shared test apps (``tiny``, ``empty``): management needs it.
ADMIN_TOKEN = "test-operator-token-0123456789"
ADMIN = {"Authorization": f"Bearer {ADMIN_TOKEN}"}


def files(pair=None, *, wide: bytes | None = None, tele: bytes | None = None, disparity: bytes | None = None,
          kind: str = "png") -> dict:
    out = {}
    if pair is not None:
        enc = pair.png if kind == "png" else pair.jpeg
        wide = enc("wide") if wide is None else wide
        tele = enc("tele") if tele is None else tele
    mime = "image/png" if kind == "png" else "image/jpeg"
    if wide is not None:
        out["wide"] = ("wide." + kind, wide, mime)
    if tele is not None:
        out["tele"] = ("tele." + kind, tele, mime)
    if disparity is not None:
        out["disparity"] = ("disparity.bin", disparity, "application/octet-stream")
    return out


def assert_problem(r: httpx.Response, status: int, *needles: str) -> dict:
    """The response is problem+json with ``status``, and its detail mentions every needle."""
    assert r.status_code == status, f"{r.status_code} != {status}: {r.text}"
    assert r.headers["content-type"].startswith(PROBLEM), r.headers["content-type"]
    body = r.json()
    assert body["status"] == status
    assert body["type"].startswith("https://") and body["title"] and body["detail"]
    for n in needles:
        assert n.lower() in body["detail"].lower(), f"{n!r} not in {body['detail']!r}"
    return body
