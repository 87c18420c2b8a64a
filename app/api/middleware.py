"""Pure ASGI middleware (no body buffering): request ids, access logs and metrics, and the upload byte
limit enforced while the body streams in."""

from __future__ import annotations

import logging
import re
import time
import uuid
from typing import Any

from starlette.types import ASGIApp, Message, Receive, Scope, Send

from app.api.metrics import ServiceMetrics
from app.api.problems import PROBLEM_MEDIA_TYPE, ProblemKind, problem_body
from app.inference.modes import FUSION_MODES
from app.services.jsonlog import request_id_var

access_log = logging.getLogger("app.access")

REQUEST_ID_HEADER = "x-request-id"
# Probes and scrapes: not "requests in flight" that a stop should wait for.
UNCOUNTED_PATHS = frozenset({"/healthz", "/readyz", "/metrics"})
_VALID_REQUEST_ID = re.compile(r"^[A-Za-z0-9._:\-=]{1,128}$")
TOO_LARGE = ProblemKind(413, "payload-too-large", "Payload too large")
# Only these carry a body that a route reads (the uploads, the default mode), and only their operations
# document 413; a body sent with GET is never read.
BODY_METHODS = frozenset({"POST", "PUT", "PATCH"})


def _header(scope: Scope, name: bytes) -> str | None:
    for k, v in scope.get("headers", ()):
        if k.lower() == name:
            return v.decode("latin-1")
    return None


class RequestContextMiddleware:
    """Gives every request an id (the client's X-Request-ID when it is a sane token, else a new one),
    echoes it in the response, logs one JSON access line and records the request's metrics."""

    def __init__(self, app: ASGIApp, metrics: ServiceMetrics) -> None:
        self.app = app
        self.metrics = metrics

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        sent = _header(scope, REQUEST_ID_HEADER.encode())
        rid = sent if sent and _VALID_REQUEST_ID.match(sent) else uuid.uuid4().hex
        scope.setdefault("state", {})["request_id"] = rid
        token = request_id_var.set(rid)
        info: dict[str, Any] = {"status": 500, "mode": None}
        t0 = time.perf_counter()
        counted = scope.get("path", "") not in UNCOUNTED_PATHS
        if counted:
            self.metrics.requests_in_flight += 1

        async def send_wrapper(message: Message) -> None:
            if message["type"] == "http.response.start":
                info["status"] = message["status"]
                headers = [(k, v) for k, v in message.get("headers", []) if k.lower() != b"x-request-id"]
                headers.append((b"x-request-id", rid.encode()))
                message = {**message, "headers": headers}
                for k, v in headers:
                    if k.lower() == b"x-fusion-mode":
                        info["mode"] = v.decode("latin-1")
            await send(message)

        try:
            await self.app(scope, receive, send_wrapper)
        finally:
            if counted:
                self.metrics.requests_in_flight -= 1
            duration = time.perf_counter() - t0
            # No route has path parameters, so a matched request's path is its route's path (and the
            # label set stays bounded); anything unmatched shares one label.
            endpoint = scope.get("path", "") if scope.get("route") is not None else "unmatched"
            mode = info["mode"] or self._requested_mode(scope)
            self.metrics.observe(endpoint, mode, info["status"], duration)
            access_log.info("%s %s %s", scope.get("method"), scope.get("path"), info["status"],
                            extra={"event": "request", "method": scope.get("method"), "path": scope.get("path"),
                                   "status": info["status"], "mode": mode,
                                   "duration_ms": round(duration * 1000, 2)})
            request_id_var.reset(token)

    @staticmethod
    def _requested_mode(scope: Scope) -> str:
        qs = scope.get("query_string", b"").decode("latin-1")
        m = re.search(r"(?:^|&)mode=([^&]*)", qs)
        if not m:
            return ""
        return m.group(1) if m.group(1) in FUSION_MODES else "invalid"


class _BodyTooLarge(Exception):
    pass


class BodyLimitMiddleware:
    """Refuses a request body over ``max_bytes`` with 413: at once when Content-Length says so, else as
    soon as the streamed bytes pass the limit (chunked uploads, lying Content-Length), without reading
    the rest. The app sees a disconnect, and its own response is replaced by the 413."""

    def __init__(self, app: ASGIApp, max_bytes: int) -> None:
        self.app = app
        self.max_bytes = max_bytes

    async def _reject(self, send: Send, detail: str) -> None:
        body = problem_body(TOO_LARGE, detail)
        await send({"type": "http.response.start", "status": 413,
                    "headers": [(b"content-type", PROBLEM_MEDIA_TYPE.encode()),
                                (b"content-length", str(len(body)).encode()), (b"connection", b"close")]})
        await send({"type": "http.response.body", "body": body})

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or scope.get("method") not in BODY_METHODS:
            await self.app(scope, receive, send)
            return
        declared = _header(scope, b"content-length")
        if declared is not None and declared.strip().isdigit() and int(declared) > self.max_bytes:
            await self._reject(send, f"the request body declares {int(declared)} bytes, over the limit of "
                                     f"{self.max_bytes} bytes")
            return
        state = {"received": 0, "exceeded": False, "started": False}

        async def limited_receive() -> Message:
            if state["exceeded"]:
                return {"type": "http.disconnect"}
            message = await receive()
            if message["type"] == "http.request":
                state["received"] += len(message.get("body", b""))
                if state["received"] > self.max_bytes:
                    state["exceeded"] = True
                    raise _BodyTooLarge()
            return message

        async def guarded_send(message: Message) -> None:
            if state["exceeded"] and not state["started"]:
                return  # the app's answer to a body cut short; the 413 below replaces it
            if message["type"] == "http.response.start":
                state["started"] = True
            await send(message)

        try:
            await self.app(scope, limited_receive, guarded_send)
        except _BodyTooLarge:
            pass
        except Exception:
            if not state["exceeded"]:
                raise
        if state["exceeded"] and not state["started"]:
            await self._reject(send, f"the request body passed the limit of {self.max_bytes} bytes while "
                                     "streaming; the rest was not read")
