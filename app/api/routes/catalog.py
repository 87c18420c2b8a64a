"""GET /fusion-modes, PUT /fusion-modes/default, GET /models. The reads take a client key when the server has
keys (they name the models, their versions and why one was refused); the PUT takes the operator token."""

from __future__ import annotations

from fastapi import APIRouter

from app.api.deps import ServiceDep
from app.api.problems import problem_responses
from app.api.schemas import (DefaultModeIn, DefaultModeOut, FusionModeOut, FusionModesOut, ModelOut, ModelsOut,
                             StereoAvailabilityOut)
from app.api.security import AdminToken, ClientKey, GuardedRoute

router = APIRouter(route_class=GuardedRoute)


@router.get("/fusion-modes", response_model=FusionModesOut, tags=["fusion modes"],
            summary="The fusion modes, whether each can run with the loaded models, and the default",
            responses=problem_responses(500), dependencies=[ClientKey])
async def get_fusion_modes(service: ServiceDep) -> FusionModesOut:
    modes = [FusionModeOut(name=m.name, description=m.description, models=list(m.models), paper_row=m.paper_row,
                           available=m.available, reason=m.reason,
                           stereo={k: StereoAvailabilityOut(available=v.available, reason=v.reason,
                                                            models=list(v.models)) for k, v in m.stereo.items()})
             for m in service.fusion_modes()]
    return FusionModesOut(default=service.default_mode, modes=modes)


@router.put("/fusion-modes/default", response_model=DefaultModeOut, tags=["fusion modes"],
            summary="Change the mode of later requests that name none",
            responses=problem_responses(409, 413, 422, 500), dependencies=[AdminToken])
async def put_default_mode(body: DefaultModeIn, service: ServiceDep) -> DefaultModeOut:
    return DefaultModeOut(default=service.set_default_mode(body.mode.value))


@router.get("/models", response_model=ModelsOut, tags=["models"],
            summary="Every model found in the model store, loaded or not", responses=problem_responses(500),
            dependencies=[ClientKey])
async def get_models(service: ServiceDep) -> ModelsOut:
    return ModelsOut(models=[ModelOut(name=c.name, version=c.version, architecture=c.architecture,
                                      profile=c.profile, sha256=c.sha256, loaded=c.loaded, metrics=c.metrics,
                                      error=c.error, backend=c.backend, onnx=c.onnx)
                                  for c in service.models()])
