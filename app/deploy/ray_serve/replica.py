"""The model deployment: one replica loads the pipeline once and runs one job at a time."""

from __future__ import annotations

import logging
import math
import os
import time
from dataclasses import dataclass
from typing import Any

from ray import serve

from app.errors import JobTimeout
from app.inference import jobs
from app.inference.cpu_budget import available_cpus, limit_threads
from app.services import jsonlog
from app.settings import Settings

log = logging.getLogger("app.deploy.ray_serve")  # the host's one logger, whichever module writes

MODEL_DEPLOYMENT = "TeleWideModel"


def _replica_threads(cfg: Settings) -> int:
    """``threads_per_worker``, else the CPUs Ray reserved for this replica (``num_cpus``): a replica shares
    its node with others, so the node's affinity and quota say nothing about its share."""
    if cfg.threads_per_worker:
        return cfg.threads_per_worker
    import ray

    reserved = ray.get_runtime_context().get_assigned_resources().get("CPU", 0)
    return max(1, math.floor(reserved)) if reserved else available_cpus()


@dataclass(frozen=True)
class ReplicaOutcome:
    result: jobs.JobResult
    run_ms: float          # inside the replica: decode + pipeline + encode
    pid: int


@serve.deployment(name=MODEL_DEPLOYMENT, max_ongoing_requests=1, max_queued_requests=8,
                  ray_actor_options={"num_cpus": 1})
class TeleWideModel:
    """One replica: the pipeline built once by :func:`jobs.setup`, one :func:`jobs.execute` per job.
    ``settings``: :class:`~app.settings.Settings` fields (TW_* environment variables apply too); this
    replica reads model_store, threads_per_worker, warmup, log_level, backend and onnx_cache."""

    def __init__(self, settings: dict[str, Any] | None = None) -> None:
        cfg = Settings(**(settings or {}))
        jsonlog.configure(cfg.log_level)
        threads = _replica_threads(cfg)
        t0 = time.perf_counter()
        limit_threads(threads)  # as a pool worker's; Ray's own runtime_env may set the environment earlier
        self._pipeline = jobs.setup(cfg.model_store.resolve(), cfg.warmup, backend=cfg.backend,
                                    onnx_cache=cfg.onnx_cache)
        log.info("model replica ready", extra={"setup_ms": round((time.perf_counter() - t0) * 1000, 1),
                                               "threads": threads})

    # Sync: Serve runs it in a thread, so health checks and cancellations are answered during a job.
    def run_job(self, job: jobs.Job, deadline_unix_s: float, request_id: str = "") -> ReplicaOutcome:
        if time.time() > deadline_unix_s:
            raise JobTimeout("the job reached a replica after its deadline and was dropped")
        token = jsonlog.request_id_var.set(request_id or None)
        t0 = time.perf_counter()
        try:
            result = jobs.execute(self._pipeline, job)
        finally:
            jsonlog.request_id_var.reset(token)
        return ReplicaOutcome(result, (time.perf_counter() - t0) * 1000, os.getpid())
