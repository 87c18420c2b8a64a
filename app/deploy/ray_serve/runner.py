"""The ingress's job runner: each job through a handle to the model deployment, with the worker pool's
backpressure, timeouts, retry after a crash and status (the package docstring has the mapping)."""

from __future__ import annotations

import asyncio
import logging
import math
import time
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager, suppress
from typing import Any

from ray import serve
from ray.exceptions import RayActorError, RayTaskError
from ray.serve.exceptions import (
    BackPressureError,
    DeploymentUnavailableError,
    ReplicaUnavailableError,
    RequestCancelledError,
)
from ray.serve.handle import DeploymentHandle

from app.deploy.ray_serve.replica import ReplicaOutcome
from app.deploy.ray_serve.status import _REPLICA_STATES, _name
from app.errors import JobTimeout, Overloaded, PoisonInput, RigError, TeleWideError
from app.inference.worker_pool import PoolOutcome, PoolStatus, WorkerError, WorkerStatus
from app.settings import Settings

log = logging.getLogger("app.deploy.ray_serve")  # the host's one logger, whichever module writes


class _ReplicaDied(Exception):
    """One attempt of a job ended with its replica's death; ``what`` says how, for the poison message."""

    def __init__(self, what: str) -> None:
        super().__init__(what)
        self.what = what


class RayJobRunner:
    """A :class:`app.services.inference.JobRunner` over a handle to the model deployment. See the package
    docstring for how its errors and status map onto the worker pool's."""

    #: While a retried job waits for a replica (the queue was full), how often it asks again.
    RETRY_POLL_S = 0.2

    def __init__(self, handle: DeploymentHandle) -> None:
        self._handle = handle
        self._inflight = 0
        self._responses: set[Any] = set()   # the calls in flight, for abandon()
        self._draining = False
        self._abandoned = False
        self._avg_run_s = 1.0
        self._replicas: tuple[WorkerStatus, ...] = ()
        self._status_error: str | None = "the replicas' status is not known yet"
        self.counters: dict[str, int] = {k: 0 for k in (
            "submitted", "completed", "failed", "crashed", "retried", "poisoned", "rejected", "expired", "dropped",
            "restarts")}

    def drain(self) -> None:
        self._draining = True

    def abandon(self) -> None:
        """The grace period is over: every call in flight is cancelled and its request answered 503."""
        self._abandoned = True
        for response in list(self._responses):
            response.cancel()

    async def run(self, job: Any, timeout_s: float, request_id: str = "") -> PoolOutcome:
        if self._draining:
            self.counters["rejected"] += 1
            raise Overloaded("the service is shutting down; retry on another instance", retry_after_s=5)
        t0 = time.perf_counter()
        deadline = time.time() + timeout_s
        self.counters["submitted"] += 1
        self._inflight += 1
        crashes: list[str] = []
        try:
            while True:
                try:
                    out = await self._attempt(job, deadline, request_id, retry=bool(crashes))
                    break
                except _ReplicaDied as died:
                    self.counters["crashed"] += 1
                    crashes.append(died.what)
                    if len(crashes) >= 2:
                        self.counters["poisoned"] += 1
                        log.error("poison input: request %s killed two replicas (%s)", request_id, "; ".join(crashes))
                        raise PoisonInput(f"this request killed two replicas in a row ({'; then '.join(crashes)}); "
                                          "it is treated as a poison input and is not retried again. Other "
                                          "requests are not affected") from None
                    self.counters["retried"] += 1
                    log.warning("the replica running request %s died (%s); retrying the job once on another "
                                "replica", request_id, died.what)
        finally:
            self._inflight -= 1
        self.counters["completed"] += 1
        self._avg_run_s = 0.8 * self._avg_run_s + 0.2 * out.run_ms / 1000
        total_ms = (time.perf_counter() - t0) * 1000
        # Serve does not say when a replica took the job: queue_ms is everything but the run itself
        # (routing, Serve's queue, moving the job and the result, and a first attempt that crashed).
        return PoolOutcome(out.result, max(0.0, total_ms - out.run_ms), out.run_ms, out.pid)

    @staticmethod
    def _stopped() -> Overloaded:
        return Overloaded("the service stopped before this request was answered; retry", retry_after_s=5)

    async def _attempt(self, job: Any, deadline: float, request_id: str, retry: bool) -> ReplicaOutcome:
        """One call to a replica, its outcome mapped to a domain error; :class:`_ReplicaDied` if it died."""
        while True:
            left = deadline - time.time()
            if left <= 0:
                self.counters["dropped"] += 1
                raise JobTimeout("the job did not finish before the request timed out (its first replica died)")
            response = self._handle.run_job.remote(job, deadline, request_id)
            self._responses.add(response)

            async def result() -> ReplicaOutcome:
                return await response

            try:
                return await asyncio.wait_for(result(), left)
            except TimeoutError:
                response.cancel()
                self.counters["dropped"] += 1
                raise JobTimeout("the job did not finish within the request's timeout; it was cancelled (a job "
                                 "still waiting for a replica is dropped and will not run)") from None
            except asyncio.CancelledError:
                task = asyncio.current_task()
                if self._abandoned and task is not None and not task.cancelling():
                    raise self._stopped() from None
                response.cancel()  # the client went away
                raise
            except RequestCancelledError:
                if self._abandoned:
                    raise self._stopped() from None
                raise JobTimeout("the job was cancelled before it finished") from None
            except BackPressureError as exc:
                if retry:  # a job already accepted waits for room rather than being refused
                    await asyncio.sleep(self.RETRY_POLL_S)
                    continue
                self.counters["rejected"] += 1
                after = exc.retry_after_s or self._avg_run_s
                raise Overloaded(f"every replica is busy and {exc.args[0]} jobs are waiting (the queue is full, "
                                 f"max_queued_requests={exc.args[1]}); retry later",
                                 retry_after_s=int(min(60, max(1, math.ceil(after))))) from None
            except RayTaskError as exc:  # the replica raised: hand on its own error
                cause = exc.cause
                if isinstance(cause, JobTimeout):
                    self.counters["expired"] += 1
                else:
                    self.counters["failed"] += 1
                if isinstance(cause, (TeleWideError, RigError)):
                    raise cause from None
                raise WorkerError(f"{type(cause).__name__}: {cause}") from None
            except (RayActorError, ReplicaUnavailableError) as exc:
                raise _ReplicaDied(f"the replica died: {type(exc).__name__}") from None
            except DeploymentUnavailableError as exc:
                self.counters["failed"] += 1
                raise Overloaded(f"the model deployment is unavailable: {exc.message}", retry_after_s=30) from None
            finally:
                self._responses.discard(response)

    def status(self) -> PoolStatus:
        workers = self._replicas
        if self._status_error is not None:
            workers = tuple(WorkerStatus(w.index, w.pid, w.state, None, 0, self._status_error) for w in workers) or (
                WorkerStatus(0, None, "unknown", None, 0, self._status_error),)
        ready = self._status_error is None and any(w.state == "ready" for w in workers)
        return PoolStatus(workers, 0, -1, self._inflight, ready, dict(self.counters))

    async def watch(self, period_s: float = 1.0) -> None:
        """Keep :meth:`status` fresh from ``serve.status()`` (a controller call, so never per request)."""
        while True:
            try:
                st = await asyncio.to_thread(serve.status)
                self._replicas, self._status_error = self._replicas_of(st)
            except Exception as exc:  # the controller is restarting, say: report it, try again
                self._status_error = f"Serve's status is unavailable: {type(exc).__name__}: {exc}"
            await asyncio.sleep(period_s)

    def _replicas_of(self, st: Any) -> tuple[tuple[WorkerStatus, ...], str | None]:
        app = st.applications.get(self._handle.app_name)
        dep = app.deployments.get(self._handle.deployment_name) if app is not None else None
        if dep is None:
            return (), f"deployment {self._handle.deployment_name!r} of application {self._handle.app_name!r} not found"
        status = _name(dep.status)
        message = None if status == "HEALTHY" else (dep.message or f"the deployment is {status}")
        out: list[WorkerStatus] = []
        # RUNNING first, so a replica's index is stable while the others come and go.
        for state, n in sorted(dep.replica_states.items(), key=lambda kv: _name(kv[0]) != "RUNNING"):
            name = _name(state)
            mapped = _REPLICA_STATES.get(name, name.lower())
            for _ in range(n):
                out.append(WorkerStatus(len(out), None, mapped, None, 0, None if mapped == "ready" else message))
        return tuple(out), None


def ray_runner(handle: DeploymentHandle, status_period_s: float = 1.0):
    """The runner factory for :func:`app.main.create_app`: a :class:`RayJobRunner` whose status is
    refreshed in the background while the app runs."""

    @asynccontextmanager
    async def start(settings: Settings) -> AsyncIterator[RayJobRunner]:
        runner = RayJobRunner(handle)
        watcher = asyncio.create_task(runner.watch(status_period_s))
        try:
            yield runner
        finally:
            watcher.cancel()
            with suppress(asyncio.CancelledError):
                await watcher

    return start
