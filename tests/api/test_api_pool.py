"""The worker pool through HTTP: backpressure (503 + Retry-After), timeouts (504, the job dropped), a
worker killed mid-job (its job retried once on another worker, the others unaffected, /readyz honest,
recovery) and a poison input that kills two workers (500, not retried a third time).

The slow jobs come from ``api_fakes.sleepy_execute``, which sleeps for the seconds a request id names
before running the real job."""

from __future__ import annotations

import asyncio
import os
import re
import signal
import threading
import time
import uuid
from multiprocessing import Pipe

import pytest

from api_fakes import crash_marker, sleepy_execute
from conftest import running_app, wait_ready
from helpers import assert_problem, files

pytestmark = pytest.mark.anyio

URL = "/v1/disparity?mode=prop&stereo=classical&format=json"


def counter(metrics_text: str, name: str) -> float:
    m = re.search(rf"^{re.escape(name)} ([0-9.e+]+)$", metrics_text, re.M)
    assert m, name
    return float(m.group(1))


@pytest.fixture(scope="module")
async def slow(empty_store):
    """One worker, one waiting slot, a 3 s timeout."""
    async with running_app(executor=sleepy_execute, model_store=empty_store, workers=1, queue_size=1,
                           request_timeout_s=3.0) as (_, client):
        yield client


@pytest.fixture(scope="module")
async def crashy(empty_store):
    """Two workers, so one can die while the other serves."""
    async with running_app(executor=sleepy_execute, model_store=empty_store, workers=2, queue_size=4,
                           request_timeout_s=60.0) as (app, client):
        yield app, client


async def test_backpressure(slow, pair):
    async def one(i):
        return await slow.post(URL, files=files(pair), headers={"X-Request-ID": f"bp{i}-sleep=0.8"})

    rs = await asyncio.gather(*(one(i) for i in range(5)))
    ok = [r for r in rs if r.status_code == 200]
    busy = [r for r in rs if r.status_code == 503]
    assert len(ok) == 2 and len(busy) == 3, [r.status_code for r in rs]  # one running + one waiting
    for r in busy:
        assert_problem(r, 503, "queue is full")
        assert int(r.headers["retry-after"]) >= 1
    for r in ok:
        assert r.json()["mode"] == "prop"
    queued = max(ok, key=lambda r: r.json()["queue_ms"])
    assert queued.json()["queue_ms"] > 500  # it waited for the first one
    text = (await slow.get("/metrics")).text
    assert counter(text, "tw_rejections_total") >= 3
    assert 'tw_requests_total{endpoint="/v1/disparity",mode="prop",status="503"} 3.0' in text
    # Capacity comes back once the queue drains.
    assert (await slow.post(URL, files=files(pair))).status_code == 200


async def test_timeout_drops_the_waiting_job(slow, pair):
    before = (await slow.get("/metrics")).text
    done0 = counter(before, 'tw_jobs_total{outcome="completed"}')
    dropped0 = counter(before, 'tw_jobs_total{outcome="dropped"}')
    t0 = time.monotonic()
    long_task = asyncio.create_task(
        slow.post(URL, files=files(pair), headers={"X-Request-ID": "long-sleep=6"}))
    # The victim must queue behind the long job, so send it only once the worker has taken that one.
    while counter((await slow.get("/metrics")).text, "tw_workers_busy") < 1:
        assert time.monotonic() - t0 < 2.0, "the long job did not start"
        await asyncio.sleep(0.02)
    t1 = time.monotonic()
    waiting = await slow.post(URL, files=files(pair), headers={"X-Request-ID": "victim"})
    running = await long_task
    elapsed, waited = time.monotonic() - t0, time.monotonic() - t1
    assert 2.9 < elapsed < 5.5, elapsed  # answered at the 3 s timeout, not after the 6 s job
    assert 2.5 < waited < 5.5, waited
    assert_problem(running, 504, "did not finish")
    assert_problem(waiting, 504, "dropped")
    # Let the long job end: the waiting one must never run afterwards.
    deadline = time.monotonic() + 60
    while True:
        after = (await slow.get("/metrics")).text
        if counter(after, 'tw_jobs_total{outcome="completed"}') > done0 and counter(after, "tw_workers_busy") == 0:
            break
        assert time.monotonic() < deadline, after
        await asyncio.sleep(0.2)
    await asyncio.sleep(1.0)  # time enough for a wrongly queued job to start
    after = (await slow.get("/metrics")).text
    assert counter(after, 'tw_jobs_total{outcome="dropped"}') == dropped0 + 1
    assert counter(after, 'tw_jobs_total{outcome="completed"}') == done0 + 1  # the long one only
    assert counter(after, "tw_workers_busy") == 0
    assert (await slow.post(URL, files=files(pair))).status_code == 200


async def _wait_for_worker_running(pool, request_id: str, timeout_s: float = 10):
    deadline = time.monotonic() + timeout_s
    while True:
        victim = next((w for w in pool.status().workers if w.request_id == request_id), None)
        if victim is not None:
            return victim
        assert time.monotonic() < deadline, pool.status()
        await asyncio.sleep(0.02)


async def test_killed_worker_is_replaced_and_its_job_retried(crashy, pair):
    """SIGKILL the worker running a request: the request still gets its 200 (the job runs again on the
    other worker), the bystander is unaffected, /readyz is 503 until the replacement is ready."""
    app, client = crashy
    pool = app.state.service.pool
    before = (await client.get("/metrics")).text
    victim_task = asyncio.create_task(
        client.post(URL, files=files(pair), headers={"X-Request-ID": "victim-sleep=2"}))
    victim = await _wait_for_worker_running(pool, "victim-sleep=2")
    bystander_task = asyncio.create_task(
        client.post(URL, files=files(pair), headers={"X-Request-ID": "bystander-sleep=1.5"}))
    await _wait_for_worker_running(pool, "bystander-sleep=1.5")
    os.kill(victim.pid, signal.SIGKILL)
    await asyncio.sleep(0.3)
    ready = await client.get("/readyz")
    assert_problem(ready, 503, "worker", "died", "SIGKILL")
    assert ready.json()["ready"] is False
    assert ready.json()["workers"][victim.index]["state"] in ("dead", "starting")
    r = await victim_task
    assert r.status_code == 200, r.text  # retried once, on another (fresh) worker
    assert r.json()["width"] == pair.wide.shape[1]
    assert (await bystander_task).status_code == 200
    await wait_ready(client, 120)
    st = (await client.get("/readyz")).json()
    assert st["ready"] is True and st["workers"][victim.index]["restarts"] >= 1
    assert st["workers"][victim.index]["pid"] != victim.pid
    rs = await asyncio.gather(*(client.post(URL, files=files(pair)) for _ in range(3)))
    assert [r.status_code for r in rs] == [200, 200, 200]
    after = (await client.get("/metrics")).text
    for outcome in ("crashed", "retried"):
        name = f'tw_jobs_total{{outcome="{outcome}"}}'
        assert counter(after, name) == counter(before, name) + 1, outcome
    assert counter(after, 'tw_jobs_total{outcome="poisoned"}') == counter(before, 'tw_jobs_total{outcome="poisoned"}')


async def test_job_that_kills_one_worker_gets_its_answer(crashy, pair):
    app, client = crashy
    rid = f"crash-once-{uuid.uuid4().hex}"
    try:
        r = await client.post(URL, files=files(pair), headers={"X-Request-ID": rid})
        assert r.status_code == 200, r.text
        assert crash_marker(rid).exists()  # it did kill the first worker
    finally:
        crash_marker(rid).unlink(missing_ok=True)
    await wait_ready(client, 120)


async def test_poison_input_kills_two_workers_and_is_not_retried_again(crashy, pair):
    app, client = crashy
    before = (await client.get("/metrics")).text
    restarts0 = counter(before, "tw_worker_restarts_total")
    r = await client.post(URL, files=files(pair), headers={"X-Request-ID": "crash-always"})
    body = assert_problem(r, 500, "two workers", "poison", "not retried")
    assert body["type"].endswith("/poison-input") and body["detail"].count("SIGKILL") == 2
    await wait_ready(client, 120)
    after = (await client.get("/metrics")).text
    assert counter(after, 'tw_jobs_total{outcome="poisoned"}') == counter(before, 'tw_jobs_total{outcome="poisoned"}') + 1
    assert counter(after, "tw_worker_restarts_total") == restarts0 + 2  # two workers, not three
    assert (await client.post(URL, files=files(pair))).status_code == 200


# -- the worker loop itself, in-process: a job that arrives after its deadline is skipped ---------------
def _setup(store, warmup):
    return "state"


def _execute(state, job):
    return ("ran", job)


async def test_worker_skips_a_job_past_its_deadline():
    import pickle

    from app.inference.worker_pool import WorkerSpec
    from app.inference.worker_process import worker_main

    parent, child = Pipe()
    spec = WorkerSpec("unused", threads=1, warmup=False, setup=_setup, execute=_execute)
    # parent_pid None: the loop in this thread, without the process-wide signal and thread settings
    t = threading.Thread(target=worker_main, args=(child, 0, pickle.dumps(spec), {}, None), daemon=True)
    t.start()
    assert parent.recv()[0] == "ready"
    parent.send((1, time.monotonic() - 1, "late", "job-1"))
    parent.send((2, time.monotonic() + 60, "on-time", "job-2"))
    assert parent.recv() == ("expired", 1, 0.0)
    kind, job_id, _, result = parent.recv()
    assert (kind, job_id, result) == ("ok", 2, ("ran", "job-2"))
    parent.send(None)
    t.join(5)
    assert not t.is_alive()
