"""The same application on Ray Serve: replicas that autoscale across a Ray cluster (and KubeRay on
Kubernetes), with no scheduler, load balancer or cluster manager of our own.

    python -m app serve --engine ray [--serve-config docker/ray/serve.yaml]  # local Ray if none runs
    serve run docker/ray/serve.yaml                                         # Serve's own CLI, same file
    kubectl apply -f docker/ray/rayservice.yaml                             # KubeRay (RayService)

Two deployments, one application (``import_path: app.deploy.ray_serve:build_app``):

* ``TeleWideIngress`` wraps, with ``@serve.ingress``, the app that :func:`app.main.create_app` builds:
  every route, schema, validation step and problem+json error is the single-machine code. Only its job
  runner differs: :class:`RayJobRunner` sends each job through a ``DeploymentHandle`` to
* ``TeleWideModel``, which loads the model store once per replica (:func:`app.inference.jobs.setup`)
  and runs :func:`app.inference.jobs.execute` per job, one at a time with ``max_ongoing_requests: 1``.

How the single-machine behaviour maps onto Serve:

* Backpressure: a replica takes ``max_ongoing_requests`` jobs; past that the handle in the ingress
  queues up to ``max_queued_requests`` and then raises ``BackPressureError``, which becomes
  :class:`~app.errors.Overloaded`, i.e. 503 + Retry-After as from the worker pool. The queue is per
  handle, so with N ingress replicas up to N x ``max_queued_requests`` jobs wait.
* Timeouts: a job carries a wall-clock deadline (``time.time()``: replicas may run on other hosts, whose
  monotonic clocks mean nothing here); past ``request_timeout_s`` the ingress cancels the call (a job
  still queued is then never run) and answers 504, and a replica skips a job that reaches it late.
* Crashes: inference is idempotent, so a job whose replica died is sent once more (Serve routes it to
  another replica, or to the replacement its health checks start); a job that kills that replica too is
  a poison input, answered :class:`~app.errors.PoisonInput` (500) and not sent again, as on the worker
  pool.
* Stopping (``python -m app serve --engine ray``, :func:`serve_forever`): the first SIGTERM or SIGINT,
  to the server or to its whole process group, drains the ingress (/readyz 503, new jobs 503 +
  Retry-After) while the requests in flight finish, for up to ``shutdown_grace_s``; then the
  applications go (and the local Ray instance with them, if this process started it) and the process
  exits 0. The same holds for a signal during the start: an ingress that already answers is drained
  as well (it may hold requests before every replica runs), one that does not is deleted. The local
  Ray instance is started with SIGTERM and SIGINT blocked, which its processes inherit, so a group
  signal stops only the server, which decides; they share its fate if it dies.
* Domain errors raised in a replica arrive as the same class (unwrapped from ``RayTaskError``), so a
  422 from the engine stays a 422 with the same detail.
* /readyz: ready while at least one model replica is RUNNING (one ingress serves many replicas; a
  replica being replaced or added must not take it out of a load balancer). ``workers`` lists the model
  replicas from ``serve.status()``; ``pid`` is null and ``restarts`` 0, since Serve replaces replicas
  itself and its public status does not count them (see ``serve status``). ``busy`` counts the jobs
  this ingress replica has in flight (running or in Serve's queue: the handle does not say which), and
  ``queue_depth`` is 0 with capacity -1 because the queue is Serve's, reported by Serve's own metrics
  (``ray_serve_deployment_queued_queries``).
"""

from __future__ import annotations

import asyncio
import logging
import math
import os
import signal
import sys
import threading
import time
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager, suppress
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, NoReturn

import yaml
from pydantic import BaseModel, ConfigDict, Field
from ray import serve
from ray.exceptions import RayActorError, RayTaskError
from ray.serve.exceptions import (
    BackPressureError,
    DeploymentUnavailableError,
    ReplicaUnavailableError,
    RequestCancelledError,
)
from ray.serve.handle import DeploymentHandle

from app.deploy import record_stop_signals
from app.errors import JobTimeout, Overloaded, PoisonInput, RigError, TeleWideError
from app.inference import jobs
from app.inference.cpu_budget import available_cpus, limit_threads
from app.inference.worker_pool import PoolOutcome, PoolStatus, WorkerError, WorkerStatus
from app.inference.worker_process import SHUTDOWN_SIGNALS
from app.services import jsonlog
from app.settings import Settings

log = logging.getLogger(__name__)

INGRESS_DEPLOYMENT = "TeleWideIngress"
MODEL_DEPLOYMENT = "TeleWideModel"
#: docker/ray/serve.yaml in a checkout (and in the image, which copies the repository).
DEFAULT_CONFIG = Path(__file__).resolve().parents[2] / "docker" / "ray" / "serve.yaml"

# Serve's replica states -> the worker states of /readyz.
_REPLICA_STATES = {"RUNNING": "ready", "STARTING": "starting", "UPDATING": "starting", "RECOVERING": "starting",
                   "PENDING_MIGRATION": "ready", "STOPPING": "stopped", "STOPPED": "stopped"}


def _name(state: Any) -> str:
    """A Serve status enum (or its string) as its plain name."""
    return str(getattr(state, "value", state))


def _replica_threads(cfg: Settings) -> int:
    """``threads_per_worker``, else the CPUs Ray reserved for this replica (``num_cpus``): a replica shares
    its node with others, so the node's affinity and quota say nothing about its share."""
    if cfg.threads_per_worker:
        return cfg.threads_per_worker
    import ray

    reserved = ray.get_runtime_context().get_assigned_resources().get("CPU", 0)
    return max(1, math.floor(reserved)) if reserved else available_cpus()


# -- the model deployment --------------------------------------------------------------------------------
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


# -- the ingress's job runner -------------------------------------------------------------------------
class _ReplicaDied(Exception):
    """One attempt of a job ended with its replica's death; ``what`` says how, for the poison message."""

    def __init__(self, what: str) -> None:
        super().__init__(what)
        self.what = what


class RayJobRunner:
    """A :class:`app.services.inference.JobRunner` over a handle to the model deployment. See the module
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


# -- the ingress deployment ---------------------------------------------------------------------------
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


# -- the application and its configuration ------------------------------------------------------------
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


def read_config(path: str | Path | None = None) -> dict[str, Any]:
    """A Serve config file as a dict (``docker/ray/serve.yaml`` by default)."""
    path = Path(path) if path is not None else DEFAULT_CONFIG
    if not path.is_file():
        raise FileNotFoundError(f"no Serve config at {path}; pass --serve-config")
    return yaml.safe_load(path.read_text())


def deploy(config: dict[str, Any], timeout_s: float = 600.0, stop: threading.Event | None = None) -> None:
    """Deploys a Serve config on the connected Ray cluster, as ``serve run CONFIG`` and KubeRay do, and
    waits until every application in it is RUNNING (or ``stop`` is set); raises RuntimeError with
    Serve's message if one fails. Serve's HTTP options apply only when this call starts Serve."""
    from ray.serve._private.api import serve_start  # the call `serve run` makes; Ray is pinned
    from ray.serve.schema import ServeDeploySchema

    schema = ServeDeploySchema.model_validate(config)
    if stop is not None and stop.is_set():
        return
    client = serve_start(http_options=schema.http_options.model_dump(), proxy_location=schema.proxy_location)
    submitted = time.time()  # an application deployed before this call does not count as running
    client.deploy_apps(schema, _blocking=False)
    names = [a.name for a in schema.applications]
    deadline = time.monotonic() + timeout_s
    while True:
        apps = serve.status().applications
        states = {n: apps[n] for n in names if n in apps and apps[n].last_deployed_time_s >= submitted - 1}
        failed = {n: a.message for n, a in states.items() if _name(a.status) == "DEPLOY_FAILED"}
        if failed:
            raise RuntimeError("deployment failed: " + "; ".join(f"{n}: {m}" for n, m in failed.items()))
        if len(states) == len(names) and all(_name(a.status) == "RUNNING" for a in states.values()):
            return
        if time.monotonic() > deadline:
            raise RuntimeError(f"not running after {timeout_s:g} s: "
                               + "; ".join(f"{n}: {_name(a.status)} {a.message}" for n, a in states.items()))
        if stop is None:
            time.sleep(0.5)
        elif stop.wait(0.5):
            return


def _connect(on_signal: Callable[[int, Any], None]) -> bool:
    """Connects to the Ray cluster of RAY_ADDRESS, or the one running here, or (none, or RAY_ADDRESS=local)
    starts a local one; True when this process started it. ``on_signal`` then handles SIGTERM and SIGINT
    (ray.init installs handlers of its own).

    A local instance is started with SIGTERM and SIGINT blocked, and its processes (GCS, raylet, the
    replicas) inherit the mask: a signal to the whole process group then stops only this server, which
    drains before it takes them down. They still die with it if it dies (Ray's fate sharing)."""
    import ray

    address = os.environ.get("RAY_ADDRESS", "auto")
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, SHUTDOWN_SIGNALS)
    try:
        started = False
        try:
            if address == "local":
                raise ConnectionError("RAY_ADDRESS=local")
            ray.init(address=address, namespace="serve")
        except ConnectionError:
            ray.init(address="local", namespace="serve", include_dashboard=False)
            started = True
    finally:
        # The handler goes in before the mask is lifted, so that a signal that came meanwhile reaches it.
        for sig in SHUTDOWN_SIGNALS:
            signal.signal(sig, on_signal)
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)
    return started


def _descendants(pid: int) -> list[int]:
    """Every process below ``pid`` (children first), from /proc."""
    parents: dict[int, list[int]] = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                ppid = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            parents.setdefault(ppid, []).append(int(d.name))
    out, todo = [], [pid]
    while todo:
        kids = parents.get(todo.pop(), [])
        out += kids
        todo += kids
    return out


def _stop_local_instance() -> None:
    """Ends the local Ray instance this process started, at once: SIGKILL to every process below this one
    (GCS, raylet, its agents and the replicas). They block SIGTERM (see :func:`_connect`), so Ray's own
    shutdown would wait seconds for each before it kills it, and the raylet's agents, which end
    themselves with SIGTERM when the raylet is gone, would stay; after the drain nothing in them is
    worth a graceful stop."""
    for pid in _descendants(os.getpid()):
        with suppress(ProcessLookupError):
            os.kill(pid, signal.SIGKILL)


def _serving_ingresses(apps: list[str]) -> list[DeploymentHandle]:
    """Handles to the applications' ingresses, of those that have a RUNNING ingress replica: they may
    hold requests, even while their model replicas still start. The others have served nothing; on a
    stop during the start they are deleted at once (without waiting), so that none comes up to take
    requests while the rest drain."""
    status = serve.status().applications
    serving, starting = [], []
    for name in apps:
        app = status.get(name)
        ingress = app.deployments.get(INGRESS_DEPLOYMENT) if app is not None else None
        running = ingress is not None and any(_name(s) == "RUNNING" and n > 0
                                              for s, n in ingress.replica_states.items())
        (serving if running else starting).append(name)
    for name in starting:
        with suppress(Exception):
            serve.delete(name, _blocking=False)
    return [serve.get_app_handle(name) for name in serving]


def _drain(handles: list[DeploymentHandle], grace_s: float, signals: list[int]) -> None:
    """/readyz 503 and new jobs 503 on every application's ingress at once, then wait (up to ``grace_s``,
    or until a second signal) for the requests in flight; those still out then are answered 503.
    ``handles``: to each application's ingress (a call reaches one replica: with several ingress
    replicas, only one of them drains)."""
    for h in handles:
        h.drain.remote().result(timeout_s=10)
    deadline = time.monotonic() + grace_s
    while time.monotonic() < deadline and len(signals) < 2:
        if sum(h.in_flight.remote().result(timeout_s=10) for h in handles) == 0:
            return
        time.sleep(0.05)
    log.warning("grace period over with requests unfinished; answering them 503")
    for h in handles:
        h.abandon.remote().result(timeout_s=10)
    deadline = time.monotonic() + 2.0
    while time.monotonic() < deadline and sum(h.in_flight.remote().result(timeout_s=10) for h in handles):
        time.sleep(0.05)


def serve_forever(host: str, port: int, config_path: str | Path | None = None,
                  store: str | Path | None = None, stop_signals: list[int] | None = None) -> NoReturn:
    """``python -m app serve --engine ray``: deploys the Serve config (HTTP on host:port; ``store``, when
    given, as every application's model_store) and serves. The first SIGINT/SIGTERM drains (see the
    module docstring), a second one cuts the drain short; then the applications are deleted (or, if
    this process started the local Ray instance, it is ended) and the process exits 0 without the
    interpreter's finalisation, which would wait on Ray's shut-down connections for seconds.
    ``stop_signals``: from :func:`app.deploy.record_stop_signals`, if the caller started recording them
    before it imported Ray (seconds)."""
    import ray

    signals = stop_signals if stop_signals is not None else record_stop_signals()

    config = read_config(config_path)
    config["http_options"] = {**(config.get("http_options") or {}), "host": host, "port": port}
    if store is not None:
        for app in config.get("applications", []):
            args = app.setdefault("args", {}) or {}
            args.setdefault("settings", {})["model_store"] = str(Path(store).resolve())
            app["args"] = args
    apps = [app["name"] for app in config.get("applications", [])]
    first = (config.get("applications") or [{}])[0]
    settings = Settings(**((first.get("args") or {}).get("settings") or {}))
    jsonlog.configure(settings.log_level)  # this process's own lines (the stop, the drain), as a replica's
    grace_s = settings.shutdown_grace_s
    stop = threading.Event()

    def on_signal(sig: int, frame: Any) -> None:
        signals.append(sig)
        stop.set()

    if signals:  # a stop before Ray was reached: nothing has started
        log.info("%s received during the start: stopping", signal.Signals(signals[0]).name)
        _exit(0)
    started = _connect(on_signal)
    if signals:  # recorded while ray.init ran, before the handler went in
        stop.set()
    status = 0
    try:
        deploy(config, stop=stop)
        if not stop.is_set():
            handles = [serve.get_app_handle(name) for name in apps]  # now, so the drain starts at once
            where = ("a local Ray instance started here" if started
                     else f"the Ray cluster at {ray.get_runtime_context().gcs_address}")
            print(f"serving on http://{host}:{port} with Ray Serve on {where}; Ctrl-C stops", flush=True)
            stop.wait()
        else:
            # A signal during the start: an ingress may already answer (its /readyz is 200 as soon as
            # one model replica runs, before every application is RUNNING) and hold requests.
            handles = _serving_ingresses(apps)
        log.info("%s received: draining", signal.Signals(signals[0]).name)
        _drain(handles, grace_s, signals)
    except Exception:
        log.exception("serving failed")
        status = 1
    finally:
        if started:
            _stop_local_instance()
        else:
            for name in apps:
                with suppress(Exception):
                    # The cluster stops the replicas on its own time: waiting for that here took 3.7 s of
                    # an idle stop (startup_bench.py --ray-address auto), and nothing is left to drain.
                    serve.delete(name, _blocking=False)
            with suppress(Exception):
                ray.shutdown()
        _exit(status)


def _exit(status: int) -> NoReturn:
    """The end of the process, once the logs are flushed, without the interpreter's finalisation."""
    logging.shutdown()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(status)
