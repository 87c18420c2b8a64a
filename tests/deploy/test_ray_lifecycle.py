"""``python -m app serve --engine ray`` as an orchestrator drives it: a real server process in a session of
its own, which starts its own local Ray instance (RAY_ADDRESS=local) from docker/ray/serve.yaml with an
empty store (the classical modes), real HTTP through httpx on a loopback port.

What must hold, as on the worker pool (tests/api/test_api_lifecycle.py): on SIGTERM or SIGINT, to the
server or to its process group, /readyz turns 503 at once and new jobs get 503 + Retry-After while a
request in flight gets its full answer; an idle server exits 0 within 2 s; no Ray process outlives it.
And a job whose replica is killed is retried once (200), while one that loses two replicas in a row is
answered 500 as a poison input.
"""

from __future__ import annotations

import importlib.util
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from contextlib import contextmanager
from pathlib import Path

import httpx
import pytest

pytest.importorskip("ray.serve", reason="Ray Serve is the optional extra: pip install -c constraints.txt -e '.[ray]'")

pytestmark = pytest.mark.ray

REPO = Path(__file__).resolve().parents[2]
# work_pixels above the slow pair's own 1.9 MP: it runs at its size, so the job takes the seconds these tests
# need to signal or kill meanwhile (the default 0.5-MP working grid answers it in a fraction of that)
URL = "/v1/disparity?mode=prop&stereo=classical&format=json&work_pixels=2000000"
PROBLEM = "application/problem+json"
READY_TIMEOUT_S = 300


def _root_conftest():
    spec = importlib.util.spec_from_file_location("_tw_root_conftest_lifecycle", REPO / "tests" / "conftest.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


render_pair = _root_conftest().render_pair


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _stat(pid: int) -> list[str] | None:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except (OSError, IndexError):
        return None


def _alive(pid: int) -> bool:
    st = _stat(pid)
    return st is not None and st[0] not in ("Z", "X")


def _descendants(pid: int) -> set[int]:
    parents: dict[int, list[int]] = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit() and (st := _stat(int(d.name))) is not None:
            parents.setdefault(int(st[1]), []).append(int(d.name))
    out, todo = set(), [pid]
    while todo:
        kids = parents.get(todo.pop(), [])
        out |= set(kids)
        todo += kids
    return out


def _model_replicas(server_pid: int) -> set[int]:
    out = set()
    for pid in _descendants(server_pid):
        try:
            if b"TeleWideModel" in Path(f"/proc/{pid}/cmdline").read_bytes() and _alive(pid):
                out.add(pid)
        except OSError:
            pass
    return out


def _ready(r: httpx.Response) -> bool:
    return r.status_code == 200


def _ingress_answers(r: httpx.Response) -> bool:
    """The application's own /readyz (not the proxy's 404 before the ingress runs), ready or not."""
    return r.headers.get("content-type", "").startswith(("application/json", PROBLEM))


@contextmanager
def ray_server(until: Callable[[httpx.Response], bool] = _ready, **env: str):
    """The server, yielded once a /readyz answer satisfies ``until`` (by default: once it is ready)."""
    port = _free_port()
    environ = {**os.environ, "RAY_ADDRESS": "local", "TW_LOG_LEVEL": "WARNING", **env}
    environ.pop("RAY_ADDRESS_FILE", None)
    empty = REPO / ".pytest_cache" / "empty_store_ray_lifecycle"
    empty.mkdir(parents=True, exist_ok=True)
    t0 = time.monotonic()
    proc = subprocess.Popen([sys.executable, "-m", "app", "serve", "--engine", "ray", "--host", "127.0.0.1",
                             "--port", str(port), "--store", str(empty)], cwd=REPO, env=environ,
                            start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    base = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + READY_TIMEOUT_S
        while True:
            assert proc.poll() is None, f"the server exited with {proc.returncode}"
            try:
                if until(httpx.get(base + "/readyz", timeout=5)):
                    break
            except httpx.TransportError:
                pass
            assert time.monotonic() < deadline, "not ready"
            time.sleep(0.2)
        print(f"--engine ray {until.__name__.strip('_')} {time.monotonic() - t0:.1f} s after start")
        yield proc, base
    finally:
        if proc.poll() is None:  # a failed test: leave nothing of this Ray instance behind
            for pid in _descendants(proc.pid) | {proc.pid}:
                try:
                    os.kill(pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
            proc.wait(30)


def _post_in_thread(base: str, files: dict) -> dict:
    out: dict = {}

    def go():
        try:
            out["response"] = httpx.post(base + URL, files=files, timeout=300)
        except httpx.HTTPError as exc:
            out["error"] = exc

    out["thread"] = threading.Thread(target=go, daemon=True)
    out["thread"].start()
    return out


def _wait_busy(base: str, timeout_s: float = 60) -> None:
    deadline = time.monotonic() + timeout_s
    while httpx.get(base + "/readyz", timeout=10).json()["busy"] < 1:
        assert time.monotonic() < deadline, "the request never reached the ingress"
        time.sleep(0.02)


@pytest.fixture(scope="module")
def slow_files():
    """A 2484x750 pair: prop/classical takes a few seconds on it, long enough to signal or kill meanwhile."""
    pair = render_pair((750, 2484), disparity_px=6)
    return {"wide": ("wide.png", pair.png("wide"), "image/png"), "tele": ("tele.png", pair.png("tele"), "image/png")}


def test_in_flight_request_finishes_after_sigterm_to_the_group(slow_files):
    # a grace period no busy machine runs out of: this test is about the drain, not the request's speed (on
    # two cores shared with a training run the request took longer than the default 10 s)
    with ray_server(TW_SHUTDOWN_GRACE_S="120") as (proc, base):
        ray_procs = _descendants(proc.pid)
        inflight = _post_in_thread(base, slow_files)
        _wait_busy(base)
        t0 = time.monotonic()
        os.killpg(proc.pid, signal.SIGTERM)
        while (ready := httpx.get(base + "/readyz", timeout=10)).status_code == 200:
            assert time.monotonic() - t0 < 1.0, "/readyz still 200 a second after SIGTERM"
            time.sleep(0.01)
        print(f"/readyz 503 {time.monotonic() - t0:.2f} s after SIGTERM")
        assert ready.status_code == 503 and ready.headers["content-type"].startswith(PROBLEM), ready.text
        assert "shutting down" in ready.json()["detail"]
        refused = httpx.post(base + URL, files=slow_files, timeout=60)
        assert refused.status_code == 503 and int(refused.headers["retry-after"]) >= 1, refused.text
        inflight["thread"].join(120)
        assert "error" not in inflight, inflight.get("error")
        r = inflight["response"]
        assert r.status_code == 200, r.text
        assert r.json()["width"] == 2484  # the full answer
        assert proc.wait(60) == 0
        print(f"stopped {time.monotonic() - t0:.1f} s after the group SIGTERM, the request in flight answered")
        deadline = time.monotonic() + 5
        while time.monotonic() < deadline and any(_alive(p) for p in ray_procs):
            time.sleep(0.1)
        assert not {p for p in ray_procs if _alive(p)}, "Ray processes outlived the server"


def test_a_request_taken_while_the_model_replica_starts_is_answered_after_sigterm(slow_files):
    """The ingress answers (503, starting) seconds before its model replica runs, and takes requests
    meanwhile: they wait in Serve's queue for that replica. A group SIGTERM then must drain as after the
    start, not end the Ray instance under them. (It did: the start still waited for every application to
    be RUNNING, and a signal there skipped the drain; CI once lost a request to it.)"""
    with ray_server(until=_ingress_answers, TW_SHUTDOWN_GRACE_S="120") as (proc, base):
        inflight = _post_in_thread(base, slow_files)
        _wait_busy(base)
        starting = httpx.get(base + "/readyz", timeout=10)
        os.killpg(proc.pid, signal.SIGTERM)
        t0 = time.monotonic()
        states = [w["state"] for w in starting.json()["workers"]]
        print(f"the model replica was {states} at the SIGTERM")
        assert starting.status_code == 503 and "ready" not in states, starting.text
        while "shutting down" not in (ready := httpx.get(base + "/readyz", timeout=10)).json().get("detail", ""):
            assert time.monotonic() - t0 < 1.0, f"/readyz not draining a second after SIGTERM: {ready.text}"
            time.sleep(0.01)
        refused = httpx.post(base + URL, files=slow_files, timeout=60)
        assert refused.status_code == 503 and int(refused.headers["retry-after"]) >= 1, refused.text
        inflight["thread"].join(180)
        assert "error" not in inflight, inflight.get("error")
        r = inflight["response"]
        assert r.status_code == 200 and r.json()["width"] == 2484, r.text
        assert proc.wait(60) == 0
        print(f"stopped {time.monotonic() - t0:.1f} s after the SIGTERM, the request taken while starting answered")


def test_killed_replicas_then_an_idle_stop(slow_files):
    """One Ray instance for three checks (each start costs tens of seconds): a killed replica means one
    retry, two in a row a poison input; then the idle server exits 0 within 2 s of SIGINT to it alone."""
    with ray_server() as (proc, base):
        # One kill: the job runs again on the replacement replica and its client gets the 200.
        (replica,) = _model_replicas(proc.pid)
        inflight = _post_in_thread(base, slow_files)
        _wait_busy(base)
        time.sleep(0.5)
        os.kill(replica, signal.SIGKILL)
        inflight["thread"].join(240)
        assert "error" not in inflight, inflight.get("error")
        r = inflight["response"]
        assert r.status_code == 200, r.text

        # Two kills in a row, the second while the retried job runs on the replacement: a poison input.
        killed = {replica}
        deadline = time.monotonic() + 120
        while not (_model_replicas(proc.pid) - killed) or httpx.get(base + "/readyz").status_code != 200:
            assert time.monotonic() < deadline
            time.sleep(0.2)
        (first,) = _model_replicas(proc.pid) - killed
        inflight = _post_in_thread(base, slow_files)
        _wait_busy(base)
        time.sleep(0.5)
        os.kill(first, signal.SIGKILL)
        killed.add(first)
        while True:  # the replacement is up: Serve hands it the retried job as soon as it is running
            assert time.monotonic() < deadline + 120 and "response" not in inflight
            workers = httpx.get(base + "/readyz", timeout=10).json()["workers"]
            if (_model_replicas(proc.pid) - killed) and any(w["state"] == "ready" for w in workers):
                break
            time.sleep(0.05)
        time.sleep(0.7)
        (second,) = _model_replicas(proc.pid) - killed
        os.kill(second, signal.SIGKILL)
        inflight["thread"].join(240)
        r = inflight["response"]
        assert r.status_code == 500 and r.headers["content-type"].startswith(PROBLEM), r.text
        assert r.json()["type"].endswith("/poison-input") and "two replicas" in r.json()["detail"]
        metrics = httpx.get(base + "/metrics").text
        assert 'tw_jobs_total{outcome="retried"} 2.0' in metrics and 'tw_jobs_total{outcome="poisoned"} 1.0' in metrics

        # Idle now: SIGINT to the server alone.
        deadline = time.monotonic() + 120
        while httpx.get(base + "/readyz", timeout=10).status_code != 200:
            assert time.monotonic() < deadline
            time.sleep(0.2)
        ray_procs = _descendants(proc.pid)
        t0 = time.monotonic()
        proc.send_signal(signal.SIGINT)
        assert proc.wait(30) == 0
        took = time.monotonic() - t0
        assert took < 2.0, took
        time.sleep(1.0)
        assert not {p for p in ray_procs if _alive(p)}, "Ray processes outlived the server"
        print(f"idle --engine ray server exited 0 {took:.2f} s after SIGINT")
