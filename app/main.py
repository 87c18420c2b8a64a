"""The application factory: ``uvicorn app.main:create_app --factory``.

Nothing heavy happens at import. :func:`create_app` builds the FastAPI app, its middleware and its
metrics; the lifespan loads and verifies the model registry, starts the job runner, builds the service,
and on shutdown stops the runner.

The job runner is how a job reaches a model, and the only thing that differs between hosts. On one
machine it is the worker pool (:func:`worker_pool_runner`: processes that each load and verify the
models; /readyz says when they are done; on shutdown they finish their jobs), served by
:mod:`app.deploy.local`. On Ray Serve it is a deployment handle (:mod:`app.deploy.ray_serve`). Routes,
schemas, validation and errors are the same code on both.
"""

from __future__ import annotations

import asyncio
import logging
from contextlib import AbstractAsyncContextManager, asynccontextmanager
from typing import Any, AsyncIterator, Callable

from fastapi import FastAPI
from fastapi.openapi.utils import get_openapi

from app.api.main import api_router, root_router
from app.api.metrics import ServiceMetrics
from app.api.middleware import BodyLimitMiddleware, RequestContextMiddleware
from app.api.problems import install_problem_handlers
from app.api.schemas import MapSummary, NotReady, Problem
from app.api.security import install_access
from app.settings import Settings

log = logging.getLogger("app.main")

API_VERSION = "1.0.0"
DESCRIPTION = (
    "Full-FOV disparity, depth and synthetic bokeh from a wide and a tele camera (TW-SMNet and its fusion "
    "modes). Images go as multipart/form-data, options as query parameters. Errors are RFC 9457 "
    "`application/problem+json`. Every route under `/v1` also answers without the prefix. A server started with "
    "client API keys (TW_API_KEYS, TW_API_KEYS_FILE) wants one on inference and the catalogue reads, as `X-API-Key` "
    "or a bearer token; management needs the operator token (TW_ADMIN_TOKEN) and is closed without one. The "
    "probes and /metrics need nothing."
)


#: Starts a job runner for the settings, yields it (a :class:`app.services.inference.JobRunner`) and
#: stops it on exit.
RunnerFactory = Callable[[Settings], AbstractAsyncContextManager[Any]]


def worker_pool_runner(execute: Callable[[Any, Any], Any] | None = None, started: Any = None) -> RunnerFactory:
    """The single-machine runner: the worker pool of ``settings.workers`` processes, each running
    ``execute`` (:func:`app.inference.jobs.execute` by default) on its own pipeline. ``started``: a pool
    started already (:mod:`app.deploy.local` starts it before it imports the web stack, so that the
    workers boot meanwhile); it is stopped on exit like one started here."""

    @asynccontextmanager
    async def start(settings: Settings) -> AsyncIterator[Any]:
        from app.inference.worker_pool import WorkerPool

        pool = started
        if pool is None:
            pool = WorkerPool.for_settings(settings, execute)
            pool.start()
        try:
            yield pool
        finally:
            await asyncio.to_thread(pool.stop, settings.shutdown_grace_s)
            log.info("worker pool stopped")

    return start


@asynccontextmanager
async def lifespan(app: FastAPI):
    from app.inference.registry import ModelRegistry
    from app.services import jsonlog
    from app.services.inference import InferenceService

    settings: Settings = app.state.settings
    jsonlog.configure(settings.log_level)
    store = settings.model_store.resolve()
    # The runner first: its workers boot (imports, model load, warm-up) while this process loads the
    # registry it validates requests with, instead of after it.
    async with app.state.runner(settings) as runner:
        # verified like the workers' but not built: this process runs no network
        registry = await asyncio.to_thread(ModelRegistry.load, store, build=False, backend=settings.backend,
                                           onnx_cache=settings.onnx_cache)
        cards = registry.cards()
        log.info("model store %s: %d loaded, %d refused", store, sum(c.loaded for c in cards),
                 sum(not c.loaded for c in cards), extra={"models": [c.tag for c in cards if c.loaded]})
        service = InferenceService(settings, registry, runner)
        if not any(m.available for m in service.fusion_modes() if m.name == settings.default_mode):
            log.warning("the default mode %r cannot run with the loaded models; requests without a mode get "
                        "409", settings.default_mode)
        app.state.service = service
        app.state.metrics.bind_pool(runner.status)
        try:
            yield
        finally:
            service.drain()  # a worker that dies from here on is not replaced
            app.state.metrics.bind_pool(lambda: None)


def _openapi(app: FastAPI) -> Callable[[], dict[str, Any]]:
    def build() -> dict[str, Any]:
        if app.openapi_schema is None:
            schema = get_openapi(title=app.title, version=app.version, description=app.description,
                                 routes=app.routes)
            components = schema.setdefault("components", {}).setdefault("schemas", {})
            for model in (Problem, NotReady, MapSummary):
                doc = model.model_json_schema(ref_template="#/components/schemas/{model}")
                for name, nested in doc.pop("$defs", {}).items():  # e.g. WorkerOut, already a component
                    components.setdefault(name, nested)
                components[model.__name__] = doc
            app.openapi_schema = schema
        return app.openapi_schema
    return build


def create_app(settings: Settings | None = None, *, executor: Callable[[Any, Any], Any] | None = None,
               runner: RunnerFactory | None = None) -> FastAPI:
    """The service. ``runner`` is how jobs reach a model: the worker pool by default, a Ray Serve
    deployment handle in :mod:`app.deploy.ray_serve`. ``executor`` replaces
    :func:`app.inference.jobs.execute` in the default pool's workers (a module-level function, pickled by
    name); tests use it to wrap jobs with delays. Give one or the other, not both."""
    if runner is not None and executor is not None:
        raise ValueError("executor belongs to the default worker pool; with a runner, give the runner its own")
    settings = settings or Settings()
    app = FastAPI(title="Tele-wide depth and bokeh", version=API_VERSION, description=DESCRIPTION,
                  lifespan=lifespan)
    app.state.settings = settings
    app.state.runner = runner or worker_pool_runner(executor)
    app.state.metrics = ServiceMetrics()
    app.include_router(api_router, prefix="/v1")
    app.include_router(api_router, include_in_schema=False)  # the unversioned alias of /v1
    app.include_router(root_router)
    install_problem_handlers(app)
    install_access(app, settings)
    # Added last = outermost: the request id exists before the body limit can refuse a request.
    app.add_middleware(BodyLimitMiddleware, max_bytes=settings.max_upload_bytes)
    app.add_middleware(RequestContextMiddleware, metrics=app.state.metrics)
    app.openapi = _openapi(app)  # type: ignore[method-assign]
    return app
