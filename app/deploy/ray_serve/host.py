"""The server process of ``python -m app serve --engine ray``: it connects to Ray (or starts a local
instance), deploys the Serve config, and on the first SIGTERM or SIGINT drains and stops."""

from __future__ import annotations

import logging
import os
import signal
import sys
import threading
import time
from contextlib import suppress
from pathlib import Path
from typing import Any, Callable, NoReturn

import yaml
from ray import serve
from ray.serve.handle import DeploymentHandle

from app.deploy import record_stop_signals
from app.deploy.ray_serve.ingress import INGRESS_DEPLOYMENT
from app.deploy.ray_serve.status import _name
from app.inference.worker_process import SHUTDOWN_SIGNALS
from app.services import jsonlog
from app.settings import Settings

log = logging.getLogger("app.deploy.ray_serve")  # the host's one logger, whichever module writes

#: docker/ray/serve.yaml in a checkout (and in the image, which copies the repository).
DEFAULT_CONFIG = Path(__file__).resolve().parents[3] / "docker" / "ray" / "serve.yaml"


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
    package docstring), a second one cuts the drain short; then the applications are deleted (or, if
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
