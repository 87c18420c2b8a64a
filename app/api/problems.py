"""The one place where errors become HTTP: each domain error class maps to one status and a problem
type, and every error body is RFC 9457 ``application/problem+json`` (type, title, status, detail,
instance, plus ``request_id`` and, for validation errors, ``errors``)."""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass
from typing import Any

from fastapi import FastAPI, Request
from fastapi.encoders import jsonable_encoder
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException as StarletteHTTPException

from app.errors import (InvalidInput, JobTimeout, ModelIntegrityError, ModelUnavailable, Overloaded,
                        PayloadTooLarge, PoisonInput, RigError, TeleWideError, UnsupportedMedia, WorkerCrashed)

log = logging.getLogger(__name__)

PROBLEM_MEDIA_TYPE = "application/problem+json"
PROBLEM_BASE = "https://tele-wide.dev/problems/"


@dataclass(frozen=True)
class ProblemKind:
    status: int
    slug: str
    title: str

    @property
    def type(self) -> str:
        return PROBLEM_BASE + self.slug


# Most specific class first: RigError is a ValueError, InvalidInput too, so order matters only among
# classes that share a base; these do not, except TeleWideError as the catch-all last.
DOMAIN_PROBLEMS: tuple[tuple[type[Exception], ProblemKind], ...] = (
    (InvalidInput, ProblemKind(422, "invalid-input", "Invalid input")),
    (RigError, ProblemKind(422, "rig-mismatch", "Wide and tele images do not fit the rig")),
    (UnsupportedMedia, ProblemKind(415, "unsupported-media", "Unsupported media type")),
    (PayloadTooLarge, ProblemKind(413, "payload-too-large", "Payload too large")),
    (ModelUnavailable, ProblemKind(409, "model-unavailable", "Model not loaded")),
    (ModelIntegrityError, ProblemKind(500, "model-integrity", "Model failed its integrity check")),
    (Overloaded, ProblemKind(503, "overloaded", "Service overloaded")),
    (JobTimeout, ProblemKind(504, "timeout", "Request timed out")),
    (PoisonInput, ProblemKind(500, "poison-input", "The request killed two workers")),
    (WorkerCrashed, ProblemKind(500, "worker-crashed", "Worker crashed")),
    (TeleWideError, ProblemKind(500, "internal", "Internal error")),
)
VALIDATION = ProblemKind(422, "validation", "Request validation failed")
INTERNAL = ProblemKind(500, "internal", "Internal error")
NOT_READY = ProblemKind(503, "not-ready", "Not ready")


def problem_kind(exc: Exception) -> ProblemKind:
    for cls, kind in DOMAIN_PROBLEMS:
        if isinstance(exc, cls):
            return kind
    return INTERNAL


def problem_response(request: Request | None, kind: ProblemKind, detail: str, *,
                     headers: dict[str, str] | None = None, **extra: Any) -> JSONResponse:
    body: dict[str, Any] = {"type": kind.type, "title": kind.title, "status": kind.status, "detail": detail}
    if request is not None:
        body["instance"] = request.url.path
        request_id = getattr(request.state, "request_id", None)
        if request_id:
            body["request_id"] = request_id
    body.update(extra)
    return JSONResponse(jsonable_encoder(body), status_code=kind.status, headers=headers,
                        media_type=PROBLEM_MEDIA_TYPE)


def problem_body(kind: ProblemKind, detail: str) -> bytes:
    """A problem body for layers below the router (the body-size middleware)."""
    return json.dumps({"type": kind.type, "title": kind.title, "status": kind.status,
                       "detail": detail}).encode()


async def _domain_error(request: Request, exc: Exception) -> JSONResponse:
    kind = problem_kind(exc)
    headers = None
    if isinstance(exc, Overloaded):
        headers = {"Retry-After": str(max(1, int(exc.retry_after_s)))}
    if kind.status >= 500:
        log.warning("request failed: %s: %s", type(exc).__name__, exc)
    return problem_response(request, kind, str(exc), headers=headers)


def _field(loc: tuple) -> str:
    return ".".join(str(p) for p in loc)


async def _validation_error(request: Request, exc: RequestValidationError) -> JSONResponse:
    errors = [{"loc": list(e.get("loc", ())), "msg": e.get("msg", ""), "type": e.get("type", "")}
              for e in exc.errors()]
    detail = "; ".join(f"{_field(e['loc'])}: {e['msg']}" for e in errors) or "the request is malformed"
    return problem_response(request, VALIDATION, detail, errors=errors)


async def _http_error(request: Request, exc: StarletteHTTPException) -> JSONResponse:
    if exc.status_code == 400:
        # No route raises 400: it comes from the body parsers (JSON that is not UTF-8, a broken multipart
        # body). The contract answers every malformed request with 422, as FastAPI does for JSON that
        # does not parse, so these get the same validation problem.
        cause = exc.__cause__ or exc.__context__
        reason = f"{exc.detail}: {cause}" if cause is not None and str(cause) else str(exc.detail)
        errors = [{"loc": ["body"], "msg": reason, "type": "body_invalid"}]
        return problem_response(request, VALIDATION, f"body: {reason}", errors=errors)
    kind = ProblemKind(exc.status_code, "http-" + str(exc.status_code), _reason(exc.status_code))
    return problem_response(request, kind, str(exc.detail), headers=getattr(exc, "headers", None))


async def _unexpected(request: Request, exc: Exception) -> JSONResponse:
    log.exception("unhandled error on %s", request.url.path)
    return problem_response(request, INTERNAL, "an unexpected error occurred; the request id identifies it "
                                               "in the logs")


def _reason(status: int) -> str:
    from http import HTTPStatus

    try:
        return HTTPStatus(status).phrase
    except ValueError:
        return "Error"


def install_problem_handlers(app: FastAPI) -> None:
    app.add_exception_handler(TeleWideError, _domain_error)
    app.add_exception_handler(RigError, _domain_error)
    app.add_exception_handler(RequestValidationError, _validation_error)
    app.add_exception_handler(StarletteHTTPException, _http_error)
    app.add_exception_handler(Exception, _unexpected)


# For the OpenAPI document: the statuses each kind of route can answer with.
PROBLEM_SCHEMA = {
    "type": "object",
    "required": ["type", "title", "status", "detail"],
    "properties": {
        "type": {"type": "string", "format": "uri"},
        "title": {"type": "string"},
        "status": {"type": "integer"},
        "detail": {"type": "string"},
        "instance": {"type": "string"},
        "request_id": {"type": "string"},
        "errors": {"type": "array", "items": {"type": "object"}},
    },
}


def problem_responses(*statuses: int) -> dict[int | str, dict[str, Any]]:
    descriptions = {413: "Request body over the byte limit, or an image declaring more pixels than the limit",
                    415: "An upload is not a PNG or JPEG",
                    422: "Invalid parameters, images or body (also a body that cannot be parsed)",
                    409: "The mode needs a model that is not loaded",
                    503: "Queue full, or the service is stopping (see Retry-After)",
                    504: "The request timed out; its job was dropped",
                    500: "Internal error; a poison input (the request killed the worker running it and, retried "
                         "once, a second one); or a worker died while the service was stopping"}
    out: dict[int | str, dict[str, Any]] = {}
    for s in statuses:
        out[s] = {"description": descriptions.get(s, _reason(s)),
                  "content": {PROBLEM_MEDIA_TYPE: {"schema": {"$ref": "#/components/schemas/Problem"}}}}
    return out
