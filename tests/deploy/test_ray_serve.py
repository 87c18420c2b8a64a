"""The application on Ray Serve, through real HTTP: a local Ray instance (2 CPUs, no dashboard) runs
docker/ray/serve.yaml, deployed the way ``python -m app serve --engine ray`` deploys it, with the tiny
store, two model replicas of one CPU each and a queue of one job. Its answers are compared with the
single-machine app's (the worker pool, driven through Starlette's TestClient), a model replica is
killed and must be replaced, and a burst past the queue must get 503.

Needs the extra: ``pip install -c constraints.txt -e '.[test,ray]'``; skipped without it.
"""

from __future__ import annotations

import asyncio
import importlib.util
import io
import socket
import sys
import time
import warnings
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import httpx
import numpy as np
import pytest
import yaml

ray = pytest.importorskip("ray", reason="Ray Serve is the optional extra: pip install -c constraints.txt -e '.[ray]'")
pytest.importorskip("ray.serve", reason="Ray Serve is the optional extra: pip install -c constraints.txt -e '.[ray]'")

with warnings.catch_warnings():  # Starlette's TestClient warns, on import, that it will move to httpx2
    warnings.simplefilter("ignore")
    from fastapi.testclient import TestClient
from ray import serve

from app.deploy import ray_serve
from app.main import create_app
from app.settings import Settings

pytestmark = pytest.mark.ray

REPO = Path(__file__).resolve().parents[2]


def _root_conftest():
    """tests/conftest.py under its own name: ``import conftest`` may find tests/api's in a full run."""
    spec = importlib.util.spec_from_file_location("_tw_root_conftest", REPO / "tests" / "conftest.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


_conftest = _root_conftest()
encode, render_pair = _conftest.encode, _conftest.render_pair
SERVE_YAML = REPO / "docker" / "ray" / "serve.yaml"
RAYSERVICE_YAML = REPO / "docker" / "ray" / "rayservice.yaml"
APP = "tele-wide"
PROBLEM = "application/problem+json"
DEPLOY_TIMEOUT_S = 300
REPLACE_TIMEOUT_S = 120


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _files(pair) -> dict:
    return {"wide": ("wide.png", pair.png("wide"), "image/png"), "tele": ("tele.png", pair.png("tele"), "image/png")}


def _model_replicas() -> set[str]:
    """Names of the model deployment's live replica actors (the GCS knows them; no dashboard needed)."""
    prefix = f"SERVE_REPLICA::{APP}#{ray_serve.MODEL_DEPLOYMENT}#"
    return {a["name"] for a in ray.util.list_named_actors(all_namespaces=True) if a["name"].startswith(prefix)}


def _wait_ready(client: httpx.Client, n_ready: int, timeout_s: float) -> dict:
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            r = client.get("/readyz")
            body = r.json()
            if r.status_code == 200 and sum(w["state"] == "ready" for w in body["workers"]) >= n_ready:
                return body
        except (httpx.TransportError, ValueError):
            body = None
        assert time.monotonic() < deadline, f"not ready with {n_ready} replicas after {timeout_s} s: {body}"
        time.sleep(0.25)


def test_configs_are_valid_and_agree():
    """serve.yaml is a valid Serve config with the settings the issue asks for, the RayService embeds
    the same config, and the builder builds the two deployments from it."""
    from ray.serve.schema import ServeDeploySchema

    raw = yaml.safe_load(SERVE_YAML.read_text())
    schema = ServeDeploySchema.model_validate(raw)
    (app,) = schema.applications
    deps = {d.name: d for d in app.deployments}
    assert set(deps) == {ray_serve.INGRESS_DEPLOYMENT, ray_serve.MODEL_DEPLOYMENT}
    model = deps[ray_serve.MODEL_DEPLOYMENT].model_dump(exclude_unset=True)
    assert "autoscaling_config" in model or "num_replicas" in model
    assert model["max_ongoing_requests"] >= 1 and model["max_queued_requests"] >= 0
    assert model["ray_actor_options"]["num_cpus"] >= 1
    threads = model["ray_actor_options"]["runtime_env"]["env_vars"]["TW_THREADS_PER_WORKER"]
    assert int(threads) == model["ray_actor_options"]["num_cpus"]

    service = yaml.safe_load(RAYSERVICE_YAML.read_text())
    assert service["kind"] == "RayService"
    assert yaml.safe_load(service["spec"]["serveConfigV2"]) == raw, "rayservice.yaml and serve.yaml differ"
    assert service["spec"]["rayClusterConfig"]["rayVersion"] == ray.__version__
    images = {c["image"] for g in [service["spec"]["rayClusterConfig"]["headGroupSpec"],
                                   *service["spec"]["rayClusterConfig"]["workerGroupSpecs"]]
              for c in g["template"]["spec"]["containers"]}
    assert images == {"tele-wide-depth:latest"}

    assert isinstance(ray_serve.build_app(app.args), serve.Application)
    with pytest.raises(ValueError, match="workers"):
        ray_serve.build_app({"settings": {"workers": 0}})  # a bad setting fails the deploy, not a request


# -- the runner's error mapping, without a cluster: a stand-in for the DeploymentHandle -------------------
class _Response:
    """What ``handle.run_job.remote(...)`` returns: awaitable, cancellable."""

    def __init__(self, outcome):
        self.outcome, self.cancelled = outcome, False

    def __await__(self):
        return self._wait().__await__()

    async def _wait(self):
        if isinstance(self.outcome, float):
            await asyncio.sleep(self.outcome)
        if isinstance(self.outcome, BaseException):
            raise self.outcome
        return self.outcome

    def cancel(self):
        self.cancelled = True


class _Handle:
    """``outcome``: what every call gives, or a list of what the calls give in turn."""

    app_name, deployment_name = APP, ray_serve.MODEL_DEPLOYMENT

    def __init__(self, outcome):
        self.outcomes = list(outcome) if isinstance(outcome, list) else None
        self.response = _Response(outcome)
        self.calls = []
        self.run_job = self

    def remote(self, job, deadline_unix_s, request_id):
        self.calls.append((job, deadline_unix_s, request_id))
        if self.outcomes is not None:
            self.response = _Response(self.outcomes.pop(0))
        return self.response


def _run(outcome, timeout_s=5.0):
    handle = _Handle(outcome)
    runner = ray_serve.RayJobRunner(handle)
    try:
        # a thread of its own: an event loop may already run in this one (Playwright's sync API does)
        with ThreadPoolExecutor(1) as pool:
            return pool.submit(asyncio.run, runner.run("job", timeout_s, "rid")).result(), runner, handle
    except BaseException as exc:  # the mapped error is what the test looks at
        return exc, runner, handle


def test_runner_maps_serve_outcomes_to_domain_errors():
    from ray.exceptions import ActorDiedError, RayTaskError
    from ray.serve.exceptions import BackPressureError

    from app.errors import InvalidInput, JobTimeout, Overloaded, PoisonInput, WorkerCrashed

    result = ray_serve.ReplicaOutcome("the result", 40.0, 1234)
    out, runner, handle = _run(result)
    assert out.result == "the result" and out.run_ms == 40.0 and out.worker_pid == 1234
    job, deadline, rid = handle.calls[0]
    assert job == "job" and rid == "rid" and 0 < deadline - time.time() <= 5.0
    assert runner.counters["completed"] == 1 and runner.status().busy == 0

    exc, runner, _ = _run(BackPressureError(num_queued_requests=8, max_queued_requests=8))
    assert isinstance(exc, Overloaded) and "queue is full" in str(exc) and exc.retry_after_s >= 1
    assert runner.counters["rejected"] == 1

    exc, runner, _ = _run(RayTaskError("run_job", "traceback", InvalidInput("the wide image is corrupt")))
    assert type(exc) is InvalidInput and str(exc) == "the wide image is corrupt"  # unwrapped, same detail

    exc, runner, _ = _run(RayTaskError("run_job", "traceback", KeyError("bug")))
    assert not isinstance(exc, InvalidInput) and "KeyError" in str(exc)  # a bug stays a 500

    # A replica that dies: the job is sent once more; when that replica dies too, it is a poison input.
    exc, runner, handle = _run(ActorDiedError())
    assert isinstance(exc, PoisonInput) and isinstance(exc, WorkerCrashed) and "two replicas" in str(exc)
    assert len(handle.calls) == 2 and runner.counters["crashed"] == 2 and runner.counters["poisoned"] == 1
    out, runner, handle = _run([ActorDiedError(), result])
    assert out.result == "the result" and len(handle.calls) == 2
    assert runner.counters["retried"] == 1 and runner.counters["poisoned"] == 0

    t0 = time.monotonic()
    exc, runner, handle = _run(30.0, timeout_s=0.3)
    assert isinstance(exc, JobTimeout) and time.monotonic() - t0 < 5
    assert handle.response.cancelled, "a timed-out call must be cancelled, so a queued job never runs"
    assert runner.counters["dropped"] == 1


# -- one Ray instance for the tests below ---------------------------------------------------------------
@pytest.fixture(scope="module")
def ray_base(tiny_store: Path):
    port = _free_port()
    config = ray_serve.read_config(SERVE_YAML)
    config["http_options"] = {"host": "127.0.0.1", "port": port}
    (app,) = config["applications"]
    app["args"] = {"settings": {"model_store": str(tiny_store), "request_timeout_s": 60}}
    ingress, model = sorted(app["deployments"], key=lambda d: d["name"] != ray_serve.INGRESS_DEPLOYMENT)
    ingress["ray_actor_options"]["num_cpus"] = 0       # the two CPUs go to the model replicas
    model.pop("autoscaling_config", None)
    model.update(num_replicas=2, max_ongoing_requests=1, max_queued_requests=1, health_check_period_s=1,
                 graceful_shutdown_timeout_s=2)
    model["ray_actor_options"]["num_cpus"] = 1
    # address="local": never attach to (and later shut down) a Ray instance someone else runs here.
    ray.init(address="local", num_cpus=2, include_dashboard=False, namespace="serve",
             object_store_memory=256 * 1024 ** 2, log_to_driver=False)
    try:
        t0 = time.monotonic()
        ray_serve.deploy(config, DEPLOY_TIMEOUT_S)
        base = f"http://127.0.0.1:{port}"
        with httpx.Client(base_url=base, timeout=120) as client:
            _wait_ready(client, 2, DEPLOY_TIMEOUT_S)
        print(f"Ray Serve app running with 2 model replicas after {time.monotonic() - t0:.1f} s")
        yield base
    finally:
        try:
            serve.shutdown()
        finally:
            ray.shutdown()


@pytest.fixture(scope="module")
def ray_client(ray_base):
    with httpx.Client(base_url=ray_base, timeout=120) as client:
        yield client


@pytest.fixture(scope="module")
def single(tiny_store: Path):
    """The single-machine app (worker pool) with the same store and one thread per worker, as a replica."""
    app = create_app(Settings(model_store=tiny_store, workers=1, threads_per_worker=1, queue_size=4))
    with TestClient(app) as client:
        deadline = time.monotonic() + 180
        while client.get("/readyz").status_code != 200:
            assert time.monotonic() < deadline, client.get("/readyz").text
            time.sleep(0.1)
        yield client


def _without_ids(body: dict) -> dict:
    return {k: v for k, v in body.items() if k != "request_id"}


# -- the same answers -----------------------------------------------------------------------------------
@pytest.mark.parametrize("mode,stereo", [("full", "learned"), ("prop", "classical"), ("rgbd", "classical")])
def test_same_disparity_as_single_machine(ray_client, single, pair, mode, stereo):
    url = f"/v1/disparity?mode={mode}&stereo={stereo}&format=npy"
    a = ray_client.post(url, files=_files(pair))
    b = single.post(url, files=_files(pair))
    assert a.status_code == 200, a.text
    assert b.status_code == 200, b.text
    for h in ("content-type", "x-fusion-mode", "x-stereo-source", "x-models"):
        assert a.headers.get(h) == b.headers.get(h), h
    da, db = np.load(io.BytesIO(a.content)), np.load(io.BytesIO(b.content))
    assert da.shape == db.shape == pair.wide.shape[:2]
    assert np.isfinite(da).any()
    # Same code, same weights, same thread count: expected bit for bit; float tolerance is the contract.
    np.testing.assert_allclose(da, db, rtol=0, atol=1e-5, equal_nan=True)
    print(f"{mode}/{stereo}: bit for bit {np.array_equal(da, db, equal_nan=True)}, "
          f"max |diff| {np.nanmax(np.abs(da - db)):.2e}")


def test_catalog_and_health_are_the_same(ray_client, single):
    for path in ("/v1/fusion-modes", "/v1/models", "/fusion-modes", "/healthz"):
        a, b = ray_client.get(path), single.get(path)
        assert a.status_code == b.status_code == 200, (path, a.text)
        assert a.json() == b.json(), path
    a, b = ray_client.get("/readyz"), single.get("/readyz")
    assert a.status_code == b.status_code == 200
    ra, rb = a.json(), b.json()
    assert set(ra) == set(rb) and ra["ready"] is rb["ready"] is True
    assert [w["state"] for w in ra["workers"]] == ["ready", "ready"]  # the two model replicas
    assert set(ra["workers"][0]) == set(rb["workers"][0])
    assert "tw_requests_total" in ray_client.get("/metrics").text


def test_management_is_closed_without_a_token(ray_client, single):
    """No TW_ADMIN_TOKEN on either host: the same 403, with the same detail (how to enable it); the other
    routes are open (no test here sends a key). With credentials: tests/deploy/test_ray_access.py."""
    for path in ("/v1/fusion-modes/default", "/fusion-modes/default"):
        a, b = ray_client.put(path, json={"mode": "sm"}), single.put(path, json={"mode": "sm"})
        assert a.status_code == b.status_code == 403, (a.text, b.text)
        assert a.headers["content-type"].startswith(PROBLEM) and "TW_ADMIN_TOKEN" in a.json()["detail"]
        assert _without_ids(a.json()) == _without_ids(b.json())
    assert ray_client.get("/v1/fusion-modes").json()["default"] == single.get("/v1/fusion-modes").json()["default"]


@pytest.mark.parametrize("case", ["not-an-image", "unknown-mode", "missing-tele", "rig-mismatch"])
def test_bad_input_is_the_same_problem(ray_client, single, pair, case):
    url, files = "/v1/disparity?format=npy", _files(pair)
    if case == "not-an-image":
        files["wide"] = ("wide.png", b"definitely not a PNG", "image/png")
    elif case == "unknown-mode":
        url += "&mode=nonsense"
    elif case == "missing-tele":
        del files["tele"]
    else:  # a tele rectangle outside the wide image: the engine's RigError, raised before any job
        url += "&tele_rect=0,0,9999,9999"
    a, b = ray_client.post(url, files=files), single.post(url, files=files)
    assert a.status_code == b.status_code and 400 <= a.status_code < 500, (a.text, b.text)
    assert a.headers["content-type"].startswith(PROBLEM) and b.headers["content-type"].startswith(PROBLEM)
    assert _without_ids(a.json()) == _without_ids(b.json())


def test_error_raised_inside_a_replica_keeps_its_class(ray_client, single):
    """A PNG whose header is fine but whose data is not passes the web-side probes and fails to decode in
    the replica: the domain error must cross Ray unchanged (same status, same detail)."""
    good = encode(render_pair((32, 64)).wide, ".png")
    at = good.index(b"IDAT") + 4
    size = int.from_bytes(good[at - 8:at - 4], "big")
    broken = good[:at] + bytes(size) + good[at + size:]  # every chunk header intact, the pixel data zeroed
    files = {"wide": ("wide.png", broken, "image/png"), "tele": ("tele.png", good, "image/png")}
    url = "/v1/disparity?mode=prop&stereo=classical&format=npy&tele_rect=16,8,48,24"
    a, b = ray_client.post(url, files=files), single.post(url, files=files)
    assert a.status_code == b.status_code, (a.text, b.text)
    assert 400 <= a.status_code < 500, a.text
    assert _without_ids(a.json()) == _without_ids(b.json())
    print("decode error from the replica:", a.status_code, a.json()["detail"])


# -- Serve's part: replacing replicas and backpressure ----------------------------------------------------
URL = "/v1/disparity?mode=prop&stereo=classical&format=json"


def test_killed_replica_is_replaced(ray_client, pair):
    before = _model_replicas()
    assert len(before) == 2, before
    victim = min(before)
    ray.kill(ray.get_actor(victim, namespace="serve"), no_restart=True)
    t0 = time.monotonic()
    statuses = []
    while True:  # requests may fail while Serve notices; they must succeed again, on two replicas
        r = ray_client.post(URL, files=_files(pair))
        statuses.append(r.status_code)
        now = _model_replicas()
        if r.status_code == 200 and victim not in now and len(now) == 2:
            break
        assert time.monotonic() - t0 < REPLACE_TIMEOUT_S, (statuses, now)
        time.sleep(0.5)
    assert all(s in (200, 500, 503) for s in statuses), statuses
    _wait_ready(ray_client, 2, REPLACE_TIMEOUT_S)
    replaced_s = time.monotonic() - t0
    rs = [ray_client.post(URL, files=_files(pair)) for _ in range(3)]
    assert [r.status_code for r in rs] == [200, 200, 200], [r.text for r in rs]
    print(f"replica replaced and serving after {replaced_s:.1f} s; statuses meanwhile {statuses}")


def test_full_queue_answers_503(ray_client):
    """Two replicas take one job each, one job may wait: a burst of six slow jobs (a 1248x376 pair,
    classical stereo) gets at most three answers in time and 503s with Retry-After for the rest, as from
    the worker pool. Serve's router counts a job as queued until it is assigned, so a burst may be
    refused a little early (its own comment says so): the test asks for some of each, not exactly 3+3."""
    big = render_pair((376, 1248), disparity_px=6)
    body = _files(big)

    def one(_):
        return ray_client.post(URL, files=body)

    t0 = time.monotonic()
    with ThreadPoolExecutor(6) as ex:
        rs = list(ex.map(one, range(6)))
    codes = sorted(r.status_code for r in rs)
    assert set(codes) <= {200, 503}, [r.text for r in rs]
    busy = [r for r in rs if r.status_code == 503]
    ok = [r for r in rs if r.status_code == 200]
    assert len(ok) >= 1 and len(busy) >= 2, (codes, time.monotonic() - t0)
    print(f"burst of 6: {codes} in {time.monotonic() - t0:.1f} s")
    for r in busy:
        assert r.headers["content-type"].startswith(PROBLEM)
        problem = r.json()
        assert problem["type"].endswith("/overloaded") and "queue is full" in problem["detail"], problem
        assert int(r.headers["retry-after"]) >= 1
    text = ray_client.get("/metrics").text
    assert f'tw_requests_total{{endpoint="/v1/disparity",mode="prop",status="503"}} {float(len(busy))}' in text
    # Capacity comes back once the burst is through.
    assert ray_client.post(URL, files=body).status_code == 200
