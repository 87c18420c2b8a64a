"""Liveness, readiness and metrics, at the root (not versioned)."""

from __future__ import annotations

from fastapi import APIRouter, Request
from fastapi.responses import JSONResponse, Response
from prometheus_client import CONTENT_TYPE_LATEST

from app.api.deps import ServiceDep
from app.api.schemas import Health, Readiness, WorkerOut

router = APIRouter(tags=["health"])


@router.get("/healthz", response_model=Health, summary="Liveness: the web process answers")
async def healthz() -> Health:
    return Health(status="ok")


@router.get("/readyz", response_model=Readiness, summary="Readiness: every worker has loaded and warmed its "
            "models", responses={503: {"model": Readiness, "description": "Workers are starting or being "
                                                                          "replaced"}})
async def readyz(service: ServiceDep) -> JSONResponse:
    st = service.pool_status()
    body = Readiness(ready=st.ready, queue_depth=st.queue_depth, busy=st.busy,
                     workers=[WorkerOut(index=w.index, pid=w.pid, state=w.state, restarts=w.restarts,
                                        error=w.error) for w in st.workers])
    return JSONResponse(body.model_dump(), status_code=200 if st.ready else 503)


@router.get("/metrics", summary="Prometheus metrics", response_class=Response,
            responses={200: {"content": {CONTENT_TYPE_LATEST.split(";")[0]: {"schema": {"type": "string"}}},
                             "description": "Prometheus text format"}})
async def metrics(request: Request) -> Response:
    return Response(request.app.state.metrics.render(), media_type=CONTENT_TYPE_LATEST)
