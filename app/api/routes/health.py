"""Liveness, readiness and metrics, at the root (not versioned)."""

from __future__ import annotations

from fastapi import APIRouter, Request
from fastapi.responses import JSONResponse, Response
from prometheus_client import CONTENT_TYPE_LATEST

from app.api.deps import ServiceDep
from app.api.problems import NOT_READY, PROBLEM_MEDIA_TYPE, problem_response, problem_responses
from app.api.schemas import Health, Readiness, WorkerOut

router = APIRouter(tags=["health"])


@router.get("/healthz", response_model=Health, summary="Liveness: the web process answers",
            responses=problem_responses(500))
async def healthz() -> Health:
    return Health(status="ok")


@router.get("/readyz", response_model=Readiness, summary="Readiness: every worker has loaded and verified its "
            "models, and the service is not stopping",
            responses={503: {"description": "Workers are starting or being replaced, or the service is stopping",
                             "content": {PROBLEM_MEDIA_TYPE: {"schema": {"$ref": "#/components/schemas/NotReady"}}}},
                       **problem_responses(500)})
async def readyz(request: Request, service: ServiceDep) -> JSONResponse:
    st = service.pool_status()
    fields = Readiness(ready=st.ready and not service.draining, queue_depth=st.queue_depth, busy=st.busy,
                       workers=[WorkerOut(index=w.index, pid=w.pid, state=w.state, restarts=w.restarts,
                                          error=w.error, request_id=w.request_id) for w in st.workers]).model_dump()
    if fields["ready"]:
        return JSONResponse(fields)
    if service.draining:
        detail = "the service is shutting down: it finishes the requests it has and takes no new ones"
    else:
        detail = "; ".join(f"worker {w.index} is {w.state}" + (f" ({w.error})" if w.error else "")
                           for w in st.workers if w.state not in ("ready", "busy")) or "no worker is ready"
    return problem_response(request, NOT_READY, detail, **fields)


@router.get("/metrics", summary="Prometheus metrics", response_class=Response,
            responses={200: {"content": {CONTENT_TYPE_LATEST.split(";")[0]: {"schema": {"type": "string"}}},
                             "description": "Prometheus text format"}, **problem_responses(500)})
async def metrics(request: Request) -> Response:
    return Response(request.app.state.metrics.render(), media_type=CONTENT_TYPE_LATEST)
