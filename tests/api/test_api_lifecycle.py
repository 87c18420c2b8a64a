"""Start and stop of ``python -m app serve``'s server (app.deploy.local) as an orchestrator drives it: a
real server process in a session of its own on a loopback port, signalled alone or as a whole process
group (systemd's default stop, Ctrl-C), with real HTTP through httpx.

What must hold: an idle server exits 0 within 2 s of SIGTERM or SIGINT, and one signalled during its
start exits 0 too; on the signal /readyz turns 503 at once and new jobs get 503 + Retry-After, while a
request in flight gets its full answer; a job still running when shutdown_grace_s is over is answered
503; a worker that dies during the stop is not replaced; no worker outlives the server, even one killed
with SIGKILL."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import httpx
import pytest

from helpers import assert_problem, files
from test_api_uvicorn import free_port, wait_http_ready

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]
URL = "/v1/disparity?mode=prop&stereo=classical&format=json"
# The server of `python -m app serve`, with the test executor (api_fakes) so that a request can be slow.
SERVE = ("import sys; sys.path.insert(0, {here!r}); from api_fakes import sleepy_execute; "
         "from app.deploy.local import main; main('127.0.0.1', {port}, 'warning', executor=sleepy_execute)")


def alive(pid: int) -> bool:
    """Running (a zombie whose parent is gone counts as exited)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return False
    return state not in ("Z", "X")


def children(pid: int) -> set[int]:
    out = set()
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                if int((d / "stat").read_text().rsplit(")", 1)[1].split()[1]) == pid:
                    out.add(int(d.name))
            except (OSError, IndexError, ValueError):
                pass
    return out


@dataclass
class Server:
    proc: subprocess.Popen
    base: str

    def worker_pids(self) -> set[int]:
        return {w["pid"] for w in httpx.get(self.base + "/readyz", timeout=10).json()["workers"] if w["pid"]}

    def signal(self, sig: int, group: bool) -> float:
        t0 = time.monotonic()
        if group:
            os.killpg(self.proc.pid, sig)  # the session leader's group: the server and its workers
        else:
            self.proc.send_signal(sig)
        return t0

    def wait_exit(self, timeout_s: float) -> int:
        return self.proc.wait(timeout=timeout_s)


@contextmanager
def running_server(store: Path, wait_ready: bool = True, **env: str):
    port = free_port()
    environ = {**os.environ, "TW_MODEL_STORE": str(store), "TW_WORKERS": "1", "TW_THREADS_PER_WORKER": "1",
               "TW_LOG_LEVEL": "WARNING", **env}
    proc = subprocess.Popen([sys.executable, "-c", SERVE.format(here=str(HERE), port=port)], cwd=REPO,
                            env=environ, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        base = f"http://127.0.0.1:{port}"
        if wait_ready:
            wait_http_ready(base)
        yield Server(proc, base)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(30)
        proc.stderr.close()


def wait_gone(pids: set[int], timeout_s: float) -> set[int]:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and any(alive(p) for p in pids):
        time.sleep(0.05)
    return {p for p in pids if alive(p)}


def wait_busy(srv: Server, request_id: str, timeout_s: float = 30) -> None:
    deadline = time.monotonic() + timeout_s
    while True:
        workers = httpx.get(srv.base + "/readyz", timeout=10).json()["workers"]
        if any(w["state"] == "busy" for w in workers):
            return
        assert time.monotonic() < deadline, f"{request_id} did not start: {workers}"
        time.sleep(0.02)


def post_in_thread(srv: Server, request_id: str, pair) -> dict:
    out: dict = {}

    def go():
        try:
            out["response"] = httpx.post(srv.base + URL, files=files(pair), headers={"X-Request-ID": request_id},
                                         timeout=120)
        except httpx.HTTPError as exc:  # a reset or a hang would land here: the test reports it
            out["error"] = exc

    out["thread"] = threading.Thread(target=go, daemon=True)
    out["thread"].start()
    return out


@pytest.mark.parametrize("sig,group", [(signal.SIGTERM, False), (signal.SIGTERM, True), (signal.SIGINT, True),
                                       (signal.SIGINT, False)],
                         ids=["sigterm-server", "sigterm-group", "sigint-group", "sigint-server"])
def test_idle_server_exits_0_within_2_s(empty_store, sig, group):
    with running_server(empty_store) as srv:
        workers = srv.worker_pids()
        assert workers
        t0 = srv.signal(sig, group)
        status = srv.wait_exit(30)
        took = time.monotonic() - t0
        assert status == 0, srv.proc.stderr.read().decode()[-2000:]
        assert took < 2.0, took
        assert not wait_gone(workers, 1.0), "a worker outlived the server"
        print(f"{signal.Signals(sig).name} to the {'group' if group else 'server'}: exited 0 in {took:.2f} s")


def _cmdline(pid: int) -> bytes:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return b""


def _signals(pid: int, which: str) -> set[int]:
    """Process ``pid``'s signals of the mask ``which`` of /proc/PID/status: "SigBlk" (blocked) or "SigCgt"
    (caught: a handler is installed)."""
    line = next(x for x in Path(f"/proc/{pid}/status").read_text().splitlines() if x.startswith(which + ":"))
    mask = int(line.split()[1], 16)
    return {n for n in range(1, 65) if mask >> (n - 1) & 1}


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["sigterm", "sigint"])
def test_a_signal_during_the_start_is_a_clean_stop(empty_store, sig):
    """Signalled (the whole group) as soon as its worker process exists, while that worker's interpreter
    boots and seconds before the listener opens. The server used to end with SIGTERM's default (status
    -15) or a KeyboardInterrupt traceback, and the worker, though meant to start with both signals
    blocked, died of a Ctrl-C in `site` (multiprocessing had unblocked them in the spawning thread)."""
    with running_server(empty_store, wait_ready=False) as srv:
        deadline = time.monotonic() + 60
        while not (workers := {p for p in children(srv.proc.pid) if b"spawn_main" in _cmdline(p)}):
            assert srv.proc.poll() is None and time.monotonic() < deadline, "no worker was started"
            time.sleep(0.002)
        blocked = [_signals(p, "SigBlk") for p in workers]  # from its first instruction: inherited
        t0 = srv.signal(sig, group=True)
        assert all(b >= {signal.SIGTERM, signal.SIGINT} for b in blocked), blocked
        status = srv.wait_exit(60)
        took = time.monotonic() - t0
        stderr = srv.proc.stderr.read().decode()
        assert status == 0 and "Traceback" not in stderr, (status, stderr[-2000:])
        assert not wait_gone(workers, 3.0), "a worker outlived the server"
        with pytest.raises(httpx.ConnectError):
            httpx.get(srv.base + "/readyz", timeout=5)
        print(f"{signal.Signals(sig).name} during the start: exited 0 in {took:.2f} s")


@pytest.mark.parametrize("engine", ["local", pytest.param("ray", marks=pytest.mark.ray)])
def test_serve_signalled_as_soon_as_it_catches_sigterm_exits_0(engine, empty_store):
    """An orchestrator may stop a server that has only just started. `serve` catches SIGTERM before it
    imports its host (a third of a second for uvicorn's stack, seconds for Ray), and a stop from then on
    exits 0 with nothing left of the process group; SIGTERM's default action used to end it with -15."""
    if engine == "ray":
        pytest.importorskip("ray.serve", reason="Ray Serve is the optional extra")
    port = free_port()
    env = {**os.environ, "RAY_ADDRESS": "local", "TW_WORKERS": "1", "TW_LOG_LEVEL": "INFO"}
    proc = subprocess.Popen([sys.executable, "-m", "app", "serve", "--engine", engine, "--host", "127.0.0.1",
                             "--port", str(port), "--store", str(empty_store)], cwd=REPO, env=env,
                            start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 30
        while signal.SIGTERM not in _signals(proc.pid, "SigCgt"):
            assert proc.poll() is None and time.monotonic() < deadline, "SIGTERM never caught"
            time.sleep(0.001)
        os.killpg(proc.pid, signal.SIGTERM)
        status = proc.wait(60)
        stderr = proc.stderr.read().decode()
        assert status == 0 and "Traceback" not in stderr, (status, stderr[-2000:])
        assert "SIGTERM received during the start: stopping" in stderr, stderr[-2000:]
        deadline = time.monotonic() + 5
        while True:  # the group is empty once every process in it has exited
            try:
                os.killpg(proc.pid, 0)
            except ProcessLookupError:
                break
            assert time.monotonic() < deadline, "a process of the server's group outlived it"
            time.sleep(0.05)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(30)
        proc.stderr.close()


def test_request_in_flight_gets_its_answer_while_new_work_is_refused(empty_store, pair):
    with running_server(empty_store, TW_SHUTDOWN_GRACE_S="20") as srv:
        workers = srv.worker_pids()
        inflight = post_in_thread(srv, "inflight-sleep=2.5", pair)
        wait_busy(srv, "inflight-sleep=2.5")
        t0 = srv.signal(signal.SIGTERM, group=True)
        ready = httpx.get(srv.base + "/readyz", timeout=10)
        assert_problem(ready, 503, "shutting down")
        assert ready.json()["ready"] is False and ready.json()["busy"] == 1
        refused = httpx.post(srv.base + URL, files=files(pair), timeout=30)
        assert_problem(refused, 503, "shutting down")
        assert int(refused.headers["retry-after"]) >= 1
        inflight["thread"].join(60)
        assert "error" not in inflight, inflight.get("error")
        r = inflight["response"]
        assert r.status_code == 200, r.text
        assert r.json()["width"] == pair.wide.shape[1] and r.json()["mode"] == "prop"  # the full answer
        assert srv.wait_exit(30) == 0
        took = time.monotonic() - t0
        assert took < 2.5 + 3.0, took  # the job's 2.5 s plus the stop itself
        assert not wait_gone(workers, 1.0)


def test_job_past_the_grace_period_is_answered_503(empty_store, pair):
    with running_server(empty_store, TW_SHUTDOWN_GRACE_S="1") as srv:
        inflight = post_in_thread(srv, "stuck-sleep=60", pair)
        wait_busy(srv, "stuck-sleep=60")
        t0 = srv.signal(signal.SIGTERM, group=False)
        inflight["thread"].join(30)
        assert "error" not in inflight, inflight.get("error")
        r = inflight["response"]
        assert_problem(r, 503, "stopped before this request was answered")
        assert int(r.headers["retry-after"]) >= 1
        assert srv.wait_exit(30) == 0
        assert time.monotonic() - t0 < 1 + 3.0


def test_worker_that_dies_during_the_stop_is_not_replaced(empty_store, pair):
    with running_server(empty_store, TW_SHUTDOWN_GRACE_S="20") as srv:
        (worker,) = srv.worker_pids()
        inflight = post_in_thread(srv, "doomed-sleep=10", pair)
        wait_busy(srv, "doomed-sleep=10")
        before = children(srv.proc.pid)
        srv.signal(signal.SIGTERM, group=True)
        time.sleep(0.3)
        os.kill(worker, signal.SIGKILL)
        inflight["thread"].join(30)
        r = inflight["response"]
        assert_problem(r, 503, "stopped before this request was answered", "SIGKILL")
        seen: set[int] = set()
        deadline = time.monotonic() + 10
        while srv.proc.poll() is None and time.monotonic() < deadline:
            seen |= children(srv.proc.pid)
            time.sleep(0.02)
        assert srv.wait_exit(10) == 0
        assert seen <= before, f"a replacement worker was started during the stop: {seen - before}"


def test_workers_exit_when_the_server_is_killed(empty_store):
    with running_server(empty_store, TW_WORKERS="2") as srv:
        workers = srv.worker_pids()
        assert len(workers) == 2
        srv.proc.kill()  # SIGKILL to the server alone: nothing of ours runs in it any more
        srv.wait_exit(10)
        assert not wait_gone(workers, 3.0), "workers outlived a killed server"


def _maps_torch(pid: int) -> bool:
    """Whether process ``pid`` has libtorch mapped (it imported torch)."""
    return "libtorch_cpu" in Path(f"/proc/{pid}/maps").read_text()


def test_only_the_workers_import_torch(tiny_store):
    """The web process verifies the store (its models are listed as loaded) without building a network:
    torch, seconds of start-up on a shared core and a few hundred MiB, lives in the workers only."""
    with running_server(tiny_store) as srv:
        cards = httpx.get(srv.base + "/v1/models", timeout=10).json()
        # the three networks and the hole selector, read from its manifest without torch
        assert len(cards["models"]) == 5 and all(c["loaded"] for c in cards["models"])
        (worker,) = srv.worker_pids()
        assert _maps_torch(worker)
        assert not _maps_torch(srv.proc.pid)
