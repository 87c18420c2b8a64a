"""The ingress deployment, the app of :func:`app.main.create_app` with the Ray job runner, and the
application that binds it to the model deployment (``import_path: app.deploy.ray_serve:build_app``)."""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, ConfigDict, Field
from ray import serve
from ray.serve.handle import DeploymentHandle

from app.deploy.ray_serve.replica import TeleWideModel
from app.deploy.ray_serve.runner import ray_runner
from app.settings import Settings

INGRESS_DEPLOYMENT = "TeleWideIngress"


@serve.deployment(name=INGRESS_DEPLOYMENT, max_ongoing_requests=100, ray_actor_options={"num_cpus": 0.5})
@serve.ingress()
class TeleWideIngress:
    """The FastAPI app of :func:`app.main.create_app`, built on each replica (its lifespan loads the
    registry for validation and the catalogue, and starts the runner; it runs no inference)."""

    def __init__(self, model: DeploymentHandle, settings: dict[str, Any] | None = None) -> None:
        self._model = model
        self._settings = dict(settings or {})
        self._app: Any = None

    def __serve_build_asgi_app__(self):
        from app.main import create_app

        self._app = create_app(Settings(**self._settings), runner=ray_runner(self._model))
        return self._app

    # Called through a handle by serve_forever's stop (async: on the replica's loop, with the app).
    async def drain(self) -> None:
        """/readyz 503 and new jobs 503 from now on; the requests in flight go on."""
        self._app.state.service.drain()

    async def in_flight(self) -> int:
        """API requests this replica has received and not answered yet."""
        return self._app.state.metrics.requests_in_flight

    async def abandon(self) -> None:
        """The grace period is over: the jobs still out are cancelled and their requests answered 503."""
        self._app.state.service.abandon()


class AppArgs(BaseModel):
    """``args`` of the application in a Serve config."""

    model_config = ConfigDict(extra="forbid")

    settings: dict[str, Any] = Field(default_factory=dict,
                                     description="Settings fields for both deployments; TW_* variables apply too.")


def build_app(args: dict[str, Any]) -> serve.Application:
    """Serve's application builder (``import_path: app.deploy.ray_serve:build_app``). The settings are
    checked here, at deploy time, so a typo fails the deployment with the field's name."""
    parsed = AppArgs.model_validate(args or {})
    Settings(**parsed.settings)
    return TeleWideIngress.bind(TeleWideModel.bind(parsed.settings), parsed.settings)
