"""Who may call what: an operator token for management, client API keys for the rest of ``/v1``.

* Management (``PUT /v1/fusion-modes/default``, which changes the answer of every client that names no
  mode) is closed unless the operator sets ``TW_ADMIN_TOKEN``: 403 with a detail saying how to open it.
  With the token set the route needs ``Authorization: Bearer <token>``; without it, or with another
  value, 401 and ``WWW-Authenticate: Bearer``. TorchServe likewise keeps its management API apart and
  token-protected by default.
* Client keys (``TW_API_KEYS``, ``TW_API_KEYS_FILE``) guard inference and the catalogue reads (GET
  fusion-modes and models): ``X-API-Key: <key>`` or ``Authorization: Bearer <key>``; missing or unknown,
  401. Without keys those routes are open, as on a private network or behind an ingress that
  authenticates (KServe and Ray Serve leave authentication to it).
* The probes and the scrape (``/healthz``, ``/readyz``, ``/metrics``) and the demo page carry no guard:
  Kubernetes probes send no credentials.

A guard is a dependency (:data:`ClientKey`, :data:`AdminToken`), so the OpenAPI document gets the security
schemes from FastAPI. FastAPI runs dependencies only after it has read and parsed the body, though, so
a router that holds guarded routes is built with ``route_class=GuardedRoute``, which runs the same check
first: a request without valid credentials is refused before its upload is parsed, and a malformed one
gets 401, not a 422 about its parameters. The dependency checks again only if the route class did not
(a route built without it is still guarded).

Secrets are compared as SHA-256 digests with :func:`hmac.compare_digest`, against every key with no early
exit: the time taken depends neither on the secret's content nor on its length, nor on which key matched.
Neither the secrets nor anything derived from them is logged.
"""

from __future__ import annotations

import hashlib
import hmac
import logging
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Callable, Coroutine

from fastapi import Depends, FastAPI, Request, Security
from fastapi.dependencies.models import Dependant
from fastapi.responses import JSONResponse, Response
from fastapi.routing import APIRoute
from fastapi.security import APIKeyHeader, HTTPBearer

from app.api.problems import PROBLEM_MEDIA_TYPE, ProblemKind, problem_response

if TYPE_CHECKING:
    from app.settings import Settings

log = logging.getLogger(__name__)

API_KEY_HEADER = "X-API-Key"
UNAUTHORIZED = ProblemKind(401, "unauthorized", "Credentials missing or not valid")
MANAGEMENT_DISABLED = ProblemKind(403, "management-disabled", "Management is disabled")
_CLIENT_REALM = 'Bearer realm="tele-wide"'
_ADMIN_REALM = 'Bearer realm="tele-wide management"'
_INVALID = ', error="invalid_token"'  # RFC 6750 section 3.1
_CHECKED = "tw.access_checked"  # scope key: the route class has run the guard

# The security schemes of the OpenAPI document. auto_error=False: the checks below decide and answer.
_API_KEY = APIKeyHeader(name=API_KEY_HEADER, scheme_name="ApiKey", auto_error=False,
                        description="A client key (TW_API_KEYS or TW_API_KEYS_FILE on the server). Needed only "
                                    "when the server has client keys; without them the route is open.")
_CLIENT_BEARER = HTTPBearer(scheme_name="ClientBearer", auto_error=False,
                            description="The same client key, as Authorization: Bearer <key>.")
_ADMIN_BEARER = HTTPBearer(scheme_name="AdminToken", auto_error=False,
                           description="The operator token (TW_ADMIN_TOKEN on the server), as Authorization: Bearer "
                                       "<token>. Without TW_ADMIN_TOKEN management answers 403.")


class AccessDenied(Exception):
    """A request without the credentials its route needs; answered as the problem ``kind``."""

    def __init__(self, kind: ProblemKind, detail: str, challenge: str | None = None) -> None:
        super().__init__(detail)
        self.kind, self.detail = kind, detail
        self.headers = {"WWW-Authenticate": challenge} if challenge else None


def _digest(secret: str) -> bytes:
    return hashlib.sha256(secret.encode("utf-8")).digest()


def _matches(presented: str, digests: tuple[bytes, ...]) -> bool:
    d = _digest(presented)
    found = False
    for known in digests:  # every key, no early exit: the time does not say which one matched
        found |= hmac.compare_digest(d, known)
    return found


def _bearer(request: Request) -> str | None:
    scheme, _, value = request.headers.get("authorization", "").strip().partition(" ")
    value = value.strip()
    return value if scheme.lower() == "bearer" and value else None


@dataclass(frozen=True)
class AccessPolicy:
    """What the settings allow, as digests. ``admin``: the operator token's, None when management is
    closed. ``clients``: one per client key; empty when the client routes are open."""

    admin: bytes | None
    clients: tuple[bytes, ...]

    @classmethod
    def from_settings(cls, settings: Settings) -> AccessPolicy:
        token = settings.admin_token
        return cls(_digest(token.get_secret_value()) if token is not None else None,
                   tuple(_digest(k) for k in settings.client_keys))

    def check_admin(self, request: Request) -> None:
        if self.admin is None:
            raise AccessDenied(MANAGEMENT_DISABLED,
                               "management is disabled on this server: the operator enables it by starting the service "
                               "with TW_ADMIN_TOKEN set to a secret, which this request then sends as "
                               "'Authorization: Bearer <token>'. The default mode can also be set at start-up with "
                               "TW_DEFAULT_MODE.")
        token = _bearer(request)
        if token is None:
            raise AccessDenied(UNAUTHORIZED, "this route needs the operator token: send 'Authorization: Bearer "
                                             "<TW_ADMIN_TOKEN>'", _ADMIN_REALM)
        if not _matches(token, (self.admin,)):
            raise AccessDenied(UNAUTHORIZED, "the bearer token is not the operator token (TW_ADMIN_TOKEN)",
                               _ADMIN_REALM + _INVALID)

    def check_client(self, request: Request) -> None:
        if not self.clients:
            return
        presented = [v for v in (request.headers.get(API_KEY_HEADER, "").strip(), _bearer(request)) if v]
        if not presented:
            raise AccessDenied(UNAUTHORIZED, f"this server needs an API key: send '{API_KEY_HEADER}: <key>' or "
                                             "'Authorization: Bearer <key>'", _CLIENT_REALM)
        if not any([_matches(v, self.clients) for v in presented]):  # a list: both are checked
            raise AccessDenied(UNAUTHORIZED, "the API key is not one this server knows", _CLIENT_REALM + _INVALID)

    def describe(self) -> str:
        management = "needs the operator token" if self.admin is not None else "closed (TW_ADMIN_TOKEN unset)"
        clients = (f"need one of {len(self.clients)} API keys" if self.clients
                   else "open (no TW_API_KEYS or TW_API_KEYS_FILE)")
        return f"management {management}; inference and catalogue {clients}"


def _policy(request: Request) -> AccessPolicy:
    return request.app.state.access


async def require_client_key(request: Request, _key: str | None = Security(_API_KEY),
                             _bearer: Any = Security(_CLIENT_BEARER)) -> None:
    """Guard of the inference and catalogue routes (the parameters declare the schemes for OpenAPI)."""
    if not request.scope.get(_CHECKED):
        _policy(request).check_client(request)


async def require_admin_token(request: Request, _bearer: Any = Security(_ADMIN_BEARER)) -> None:
    """Guard of the management routes."""
    if not request.scope.get(_CHECKED):
        _policy(request).check_admin(request)


#: ``dependencies=[ClientKey]`` on a route or its router: a client key when the server has keys.
ClientKey = Depends(require_client_key)
#: ``dependencies=[AdminToken]``: the operator token; 403 when the server has none.
AdminToken = Depends(require_admin_token)

Check = Callable[[AccessPolicy, Request], None]
_CHECKS: dict[Callable[..., Any], Check] = {require_client_key: AccessPolicy.check_client,
                                            require_admin_token: AccessPolicy.check_admin}


def _checks(dependant: Dependant) -> list[Check]:
    """The checks of the guards among a route's dependencies (and theirs)."""
    out: list[Check] = []
    for d in dependant.dependencies:
        check = _CHECKS.get(d.call)  # type: ignore[arg-type]
        out += [check] if check else _checks(d)
    return out


def _problem_doc(description: str, challenge: bool) -> dict[str, Any]:
    """A fresh response object per route: FastAPI fills these in place."""
    doc: dict[str, Any] = {"description": description,
                           "content": {PROBLEM_MEDIA_TYPE: {"schema": {"$ref": "#/components/schemas/Problem"}}}}
    if challenge:
        doc["headers"] = {"WWW-Authenticate": {"description": "Bearer, with error=\"invalid_token\" when the "
                                                              "credential was sent but is not valid",
                                               "schema": {"type": "string"}}}
    return doc


_CLIENT_401 = "This server has client API keys and the request sent none, or one it does not know"
_ADMIN_401 = "The operator token is missing or wrong"
_ADMIN_403 = "Management is disabled: the server was started without TW_ADMIN_TOKEN"


class GuardedRoute(APIRoute):
    """A route that runs its guard (:data:`ClientKey`, :data:`AdminToken`, on the route or on its own
    router) before FastAPI reads the body, and documents the answers the guard adds: 401 (and 403 for
    management) and, for the client guard, that the key is optional (``{}`` in ``security``): the
    same document describes a server with keys and one without."""

    def __init__(self, path: str, endpoint: Callable[..., Any], **kwargs: Any) -> None:
        super().__init__(path, endpoint, **kwargs)
        checks = _checks(self.dependant)
        added: dict[int | str, dict[str, Any]] = {}
        if AccessPolicy.check_client in checks:
            added[401] = _problem_doc(_CLIENT_401, challenge=True)
            self.openapi_extra = {**(self.openapi_extra or {}), "security": [{}]}  # appended: optional
        if AccessPolicy.check_admin in checks:
            added[401] = _problem_doc(_ADMIN_401, challenge=True)
            added[403] = _problem_doc(_ADMIN_403, challenge=False)
        if added:
            self.responses = dict(sorted({**added, **self.responses}.items(), key=lambda kv: str(kv[0])))

    def get_route_handler(self) -> Callable[[Request], Coroutine[Any, Any, Response]]:
        handler = super().get_route_handler()
        checks = _checks(self.dependant)
        if not checks:
            return handler

        async def guarded(request: Request) -> Response:
            policy = _policy(request)
            for check in checks:
                check(policy, request)
            request.scope[_CHECKED] = True
            return await handler(request)

        return guarded


async def _denied(request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, AccessDenied)
    return problem_response(request, exc.kind, exc.detail, headers=exc.headers)


def install_access(app: FastAPI, settings: Settings) -> None:
    """The app's access policy from ``settings`` (on ``app.state.access``) and the answer to a refusal."""
    app.state.access = AccessPolicy.from_settings(settings)
    app.add_exception_handler(AccessDenied, _denied)
    log.info("access: %s", app.state.access.describe())
