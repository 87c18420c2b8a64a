"""Soak test: sustained mixed load on a live server on 127.0.0.1, with workers killed mid-run.

    python benchmarks/soak.py --host local --requests 2000 --concurrency 16 --kills 6
    python benchmarks/soak.py --host ray   --requests 2000 --concurrency 16 --kills 6

It starts the server itself on a free loopback port (``python -m app serve``, or ``--engine ray`` with a
local Ray instance of its own), waits for /readyz, then keeps ``--concurrency`` clients (at most 16)
busy until ``--requests`` are answered or ``--max-time`` seconds have passed, whichever comes first.

The requests are a fixed mix (seeded): valid disparity requests on pairs of three sizes (416x128,
832x250, 1242x375) in the default mode and in prop, valid bokeh requests and catalogue reads, and
invalid ones (an unknown mode, bytes that are not an image, a missing tele image, a rig that does not
fit, a PNG whose pixel data is corrupt, a body that is not JSON). Each kind has the answers it may get:
200 for a valid one, its documented 4xx for an invalid one, and, for any request that becomes a job,
503 with Retry-After when the queue is full (the client then waits as told, at most ``--backoff-cap``
seconds, before its next request). Anything else is a lost request: another status (a 5xx above all),
a connection reset, or no answer within ``--timeout`` seconds (a hang).

``--kills`` times, spread over the run, a worker that is running a job (a model replica on Ray) is
killed with SIGKILL; the requests in flight at that moment are followed to their answers. A killed job
is retried once on a fresh worker, so they must get their 200 too.

It reports p50/p95/p99 latency (all requests, and the valid ones per kind), throughput, the share of
503s, resident memory of the web process and of the whole server (workers or Ray included) at the start,
at request 200 and at the end, open file descriptors of the web process, the pool's job counters, and
exits 1 if any request was lost (or RSS grew 5 % or more from request 200 to the end, with
``--rss-limit``). ``--json`` writes everything to a file.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from collections import Counter, defaultdict
from dataclasses import dataclass, field
from pathlib import Path

import httpx

sys.path.insert(0, str(Path(__file__).resolve().parent))
from service_bench import REPO, free_port, pct, png, rss_mb, textured_pair, wait_ready  # noqa: E402

MAX_CONCURRENCY = 16
SIZES = {"small": (128, 416), "medium": (250, 832), "large": (375, 1242)}


@dataclass(frozen=True)
class Kind:
    """One kind of request: how to send it and the statuses it may get (503 only with Retry-After)."""

    name: str
    weight: int
    method: str
    url: str
    body: dict | bytes | None
    expect: frozenset[int]
    valid: bool


def _corrupt_png(data: bytes) -> bytes:
    """Every chunk header intact, the pixel data zeroed: passes the web side's probes, fails to decode in
    the worker."""
    at = data.index(b"IDAT") + 4
    size = int.from_bytes(data[at - 8:at - 4], "big")
    return data[:at] + bytes(size) + data[at + size:]


def request_kinds() -> list[Kind]:
    pairs = {name: tuple(png(a) for a in textured_pair(hw, seed=i)) for i, (name, hw) in enumerate(SIZES.items())}

    def upload(size: str, wide: bytes | None = None, tele: bytes | None | bool = True) -> dict:
        w, t = pairs[size]
        out = {"wide": ("wide.png", wide if wide is not None else w, "image/png")}
        if tele is not False:
            out["tele"] = ("tele.png", t if tele is True else tele, "image/png")
        return out

    job, ok = frozenset({200, 503}), 200
    return [
        Kind("disparity-small-default", 20, "POST", "/v1/disparity?format=json", upload("small"), job, True),
        Kind("disparity-medium-prop", 14, "POST", "/v1/disparity?mode=prop&stereo=classical",
             upload("medium"), job, True),
        Kind("disparity-large-default", 10, "POST", "/v1/disparity?format=npy", upload("large"), job, True),
        Kind("bokeh-small", 12, "POST", "/v1/bokeh?focus_x=200&focus_y=64", upload("small"), job, True),
        Kind("catalog", 8, "GET", "/v1/fusion-modes", None, frozenset({ok}), True),
        Kind("invalid-mode", 6, "POST", "/v1/disparity?mode=nonsense", upload("small"), frozenset({422}), False),
        Kind("not-an-image", 6, "POST", "/v1/disparity", upload("small", wide=b"this is not a PNG"),
             frozenset({415}), False),
        Kind("missing-tele", 6, "POST", "/v1/disparity", upload("small", tele=False), frozenset({422}), False),
        Kind("rig-does-not-fit", 6, "POST", "/v1/disparity?tele_rect=0,0,9999,9999", upload("small"),
             frozenset({422}), False),
        Kind("corrupt-pixels", 6, "POST", "/v1/disparity?mode=prop&stereo=classical",
             upload("small", wide=_corrupt_png(pairs["small"][0])), frozenset({422, 503}), False),
        # No operator token sent: refused before the (malformed) body is read; 403 without TW_ADMIN_TOKEN, else 401.
        Kind("management-refused", 6, "PUT", "/v1/fusion-modes/default", b"\x80abc", frozenset({401, 403}), False),
    ]


@dataclass
class Outcome:
    index: int                  # in the plan: its request id is soak-<index>
    kind: str
    status: int | None          # None: no HTTP answer
    error: str | None
    latency_s: float
    retry_after_s: float | None
    started: float
    ended: float


@dataclass
class Host:
    """The server under test: how to start it, find its web process and its killable workers."""

    name: str
    proc: subprocess.Popen
    base: str
    log: Path
    ready_s: float = 0.0
    kill_log: list[dict] = field(default_factory=list)

    def descendants(self) -> list[int]:
        parents: dict[int, list[int]] = defaultdict(list)
        for d in Path("/proc").iterdir():
            if d.name.isdigit():
                try:
                    parents[int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])].append(int(d.name))
                except (OSError, IndexError, ValueError):
                    pass
        out, todo = [], [self.proc.pid]
        while todo:
            kids = parents.get(todo.pop(), [])
            out += kids
            todo += kids
        return out

    def _by_cmdline(self, needle: bytes) -> list[int]:
        out = []
        for pid in self.descendants():
            try:
                if needle in Path(f"/proc/{pid}/cmdline").read_bytes():
                    out.append(pid)
            except OSError:
                pass
        return out

    def web_pid(self) -> int:
        """The process that parses HTTP and runs the app: the server itself, or Ray's ingress replica."""
        if self.name == "local":
            return self.proc.pid
        found = self._by_cmdline(b"TeleWideIngress")
        return found[0] if found else self.proc.pid

    async def busy_worker(self, client: httpx.AsyncClient) -> tuple[int, str | None] | None:
        """(pid, request id) of a worker (model replica) that is running a job now, if any; Ray does not
        say which request a replica runs."""
        st = (await client.get("/readyz")).json()
        if self.name == "local":
            busy = [(w["pid"], w.get("request_id")) for w in st["workers"] if w["state"] == "busy" and w["pid"]]
            return busy[0] if busy else None
        replicas = self._by_cmdline(b"TeleWideModel")
        return (replicas[0], None) if replicas and st["busy"] > 0 else None


def start_host(name: str, store: Path, workers: int) -> Host:
    port = free_port()
    log = Path(tempfile.mkdtemp(prefix="tw-soak-")) / "server.log"
    env = {**os.environ, "TW_MODEL_STORE": str(store), "TW_LOG_LEVEL": "WARNING"}
    cmd = [sys.executable, "-m", "app", "serve", "--host", "127.0.0.1", "--port", str(port), "--log-level", "warning"]
    if name == "ray":
        cmd[4:4] = ["--engine", "ray"]
        env["RAY_ADDRESS"] = "local"  # a Ray instance of its own, never one that runs here already
    else:
        env["TW_WORKERS"] = str(workers)
    proc = subprocess.Popen(cmd, cwd=REPO, env=env, start_new_session=True, stdout=subprocess.DEVNULL,
                            stderr=log.open("w"))
    host = Host(name, proc, f"http://127.0.0.1:{port}", log)
    host.ready_s = wait_ready(host.base, proc, 600)
    return host


def fds(pid: int) -> int:
    try:
        return len(os.listdir(f"/proc/{pid}/fd"))
    except OSError:
        return -1


def rss_self_mb(pid: int) -> float:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    except OSError:
        pass
    return float("nan")


def sample(host: Host) -> dict:
    web = host.web_pid()
    return {"web_rss_mib": round(rss_self_mb(web), 1), "server_rss_mib": round(rss_mb(host.proc.pid), 1),
            "web_fds": fds(web)}


async def soak(host: Host, kinds: list[Kind], n: int, max_time_s: float, concurrency: int, kills: int,
               timeout_s: float, seed: int, backoff_cap_s: float) -> dict:
    rng = random.Random(seed)
    plan = rng.choices(kinds, weights=[k.weight for k in kinds], k=n)
    by_name = {k.name: k for k in kinds}
    outcomes: list[Outcome] = []
    in_flight: dict[int, str] = {}
    samples: dict[str, dict] = {"start": sample(host)}
    kill_at = {round(n * (i + 1) / (kills + 1)) for i in range(kills)}
    pending_kills: list[int] = []
    next_index = iter(range(n))
    t_start = time.monotonic()
    limits = httpx.Limits(max_connections=concurrency, max_keepalive_connections=concurrency)

    async def one(client: httpx.AsyncClient, i: int) -> Outcome:
        kind = plan[i]
        t0 = time.monotonic()
        in_flight[i] = kind.name
        status, error, retry_after = None, None, None
        headers = {"x-request-id": f"soak-{i}"}
        try:
            if kind.method == "GET":
                r = await client.get(kind.url, headers=headers)
            elif kind.method == "PUT":
                r = await client.put(kind.url, content=kind.body, headers={**headers, "content-type": "application/json"})
            else:
                r = await client.post(kind.url, files=kind.body, headers=headers)
            status = r.status_code
            retry_after = float(r.headers["retry-after"]) if r.headers.get("retry-after", "").isdigit() else None
        except httpx.TimeoutException:
            error = "no answer (hang)"
        except httpx.HTTPError as exc:
            error = f"{type(exc).__name__}: {exc}"
        finally:
            del in_flight[i]
        t1 = time.monotonic()
        outcome = Outcome(i, kind.name, status, error, t1 - t0, retry_after, t0 - t_start, t1 - t_start)
        outcomes.append(outcome)
        done = len(outcomes)
        if done == 200:
            samples["at_200"] = sample(host)
        if done in kill_at:
            pending_kills.append(done)
        return outcome

    async def client_loop(client: httpx.AsyncClient) -> None:
        for i in next_index:
            if time.monotonic() - t_start > max_time_s:
                return
            last = await one(client, i)
            if backoff_cap_s and last.status == 503 and last.retry_after_s:
                # as a well-behaved client does: wait as told (capped) before the next request
                await asyncio.sleep(min(backoff_cap_s, last.retry_after_s))

    answered: set[int] = set()

    async def settled(client: httpx.AsyncClient) -> bool:
        """Every request in flight at the last kill has its answer, and every worker is ready again: a kill
        now cannot hit a job that an earlier kill already made run a second time (two kills of the same
        job are a poison input, which tests/api and tests/deploy check on purpose; here they would only be
        the harness's doing)."""
        answered.update(o.index for o in outcomes)
        earlier = set(host.kill_log[-1]["in_flight"]) if host.kill_log else set()
        return earlier <= answered and (await client.get("/readyz")).status_code == 200

    async def killer(client: httpx.AsyncClient, stop: asyncio.Event) -> None:
        """At each kill point, SIGKILL a worker that runs a job, and note which requests were in flight."""
        while not stop.is_set():
            if pending_kills:
                at = pending_kills.pop(0)
                deadline = time.monotonic() + 180
                while not stop.is_set() and time.monotonic() < deadline and not await settled(client):
                    await asyncio.sleep(0.1)
                while time.monotonic() < deadline and not stop.is_set():
                    busy = await host.busy_worker(client)
                    if busy is not None:
                        pid, running = busy
                        await asyncio.sleep(0.2)  # well into the job
                        victims = sorted(in_flight)
                        try:
                            os.kill(pid, signal.SIGKILL)
                        except ProcessLookupError:
                            continue
                        host.kill_log.append({"after_request": at, "pid": pid, "in_flight": victims,
                                              "running": running, "t_s": round(time.monotonic() - t_start, 2)})
                        break
                    await asyncio.sleep(0.05)
            await asyncio.sleep(0.05)

    async with httpx.AsyncClient(base_url=host.base, timeout=timeout_s, limits=limits) as client, \
            httpx.AsyncClient(base_url=host.base, timeout=30) as control:
        stop = asyncio.Event()
        killing = asyncio.create_task(killer(control, stop))
        await asyncio.gather(*(client_loop(client) for _ in range(concurrency)))
        wall = time.monotonic() - t_start
        stop.set()
        await killing
        samples["end"] = sample(host)
        metrics = (await control.get("/metrics")).text

    return report(host, outcomes, by_name, samples, metrics, wall, concurrency)


def _lost(o: Outcome, kind: Kind) -> str | None:
    if o.status is None:
        return o.error
    if o.status not in kind.expect:
        return f"status {o.status}"
    if o.status == 503 and not o.retry_after_s:
        return "503 without Retry-After"
    return None


def _counter(metrics: str, name: str) -> float | None:
    for line in metrics.splitlines():
        if line.startswith(name + " "):
            return float(line.split()[1])
    return None


def report(host: Host, outcomes: list[Outcome], kinds: dict[str, Kind], samples: dict, metrics: str, wall: float,
           concurrency: int) -> dict:
    lat = [o.latency_s * 1000 for o in outcomes]
    lost = [(i, o, why) for i, o in enumerate(outcomes) if (why := _lost(o, kinds[o.kind])) is not None]
    statuses = Counter(o.status if o.status is not None else "no answer" for o in outcomes)
    per_kind = {}
    for name in kinds:
        mine = [o for o in outcomes if o.kind == name]
        ok = [o.latency_s * 1000 for o in mine if o.status == 200]
        per_kind[name] = {"n": len(mine), "statuses": dict(Counter(o.status for o in mine)),
                          "p50_ms_200": round(pct(ok, 50), 1), "p95_ms_200": round(pct(ok, 95), 1)}
    start, at200, end = samples["start"], samples.get("at_200", samples["start"]), samples["end"]
    growth = {k: round(100 * (end[k] - at200[k]) / at200[k], 2) for k in ("web_rss_mib", "server_rss_mib")}
    by_index = {o.index: o for o in outcomes}
    victims = {i for k in host.kill_log for i in k["in_flight"]}
    on_killed = [k["running"] for k in host.kill_log if k.get("running")]
    at_kills = {
        "kills": len(host.kill_log),
        "requests_in_flight": len(victims),
        "their_statuses": dict(Counter(by_index[i].status for i in victims if i in by_index)),
        # the job the killed worker was running (known on the worker pool; Ray does not say)
        "running_on_killed_worker": dict(Counter(by_index[int(rid.split("-")[1])].status for rid in on_killed
                                                 if rid.startswith("soak-") and int(rid.split("-")[1]) in by_index)),
    }
    return {
        "host": host.name, "ready_s": round(host.ready_s, 1), "requests": len(outcomes),
        "concurrency": concurrency, "wall_s": round(wall, 1),
        "throughput_rps": round(len(outcomes) / wall, 2),
        "throughput_200_rps": round(statuses.get(200, 0) / wall, 2),
        "share_503": round(statuses.get(503, 0) / max(1, len(outcomes)), 4),
        "latency_ms": {"p50": round(pct(lat, 50), 1), "p95": round(pct(lat, 95), 1), "p99": round(pct(lat, 99), 1)},
        "statuses": {str(k): v for k, v in sorted(statuses.items(), key=lambda kv: str(kv[0]))},
        "per_kind": per_kind,
        "lost": len(lost), "lost_examples": [{"kind": o.kind, "why": why} for _, o, why in lost[:20]],
        # 503 with Retry-After is the documented answer to overload; any other 5xx is a lost request
        "server_errors": sum(v for k, v in statuses.items() if isinstance(k, int) and k >= 500 and k != 503),
        "kills": host.kill_log,
        "in_flight_at_kills": at_kills,
        "memory": {"start": start, "at_request_200": at200, "end": end, "growth_from_200_pct": growth},
        "counters": {k: _counter(metrics, f'tw_jobs_total{{outcome="{k}"}}')
                     for k in ("completed", "crashed", "retried", "poisoned", "failed", "expired", "dropped")}
        | {"restarts": _counter(metrics, "tw_worker_restarts_total"),
           "rejected": _counter(metrics, "tw_rejections_total")},
        "load_average": os.getloadavg(),
    }


def print_report(r: dict) -> None:
    print(f"\nhost {r['host']}: ready {r['ready_s']} s after start; {r['requests']} requests at concurrency "
          f"{r['concurrency']} in {r['wall_s']} s; load average now {r['load_average'][0]:.2f}")
    print(f"  latency p50 {r['latency_ms']['p50']} ms, p95 {r['latency_ms']['p95']} ms, p99 {r['latency_ms']['p99']} ms"
          f"; throughput {r['throughput_rps']} req/s ({r['throughput_200_rps']} answered 200/s)")
    print(f"  statuses {r['statuses']}; 503 share {100 * r['share_503']:.1f} %; 5xx other than 503 {r['server_errors']}; lost {r['lost']}")
    for name, k in r["per_kind"].items():
        print(f"    {name:26s} n={k['n']:4d}  p50(200) {k['p50_ms_200']:8.1f} ms  p95(200) {k['p95_ms_200']:8.1f} ms  "
              f"{k['statuses']}")
    m = r["memory"]
    print(f"  web RSS {m['start']['web_rss_mib']} -> {m['at_request_200']['web_rss_mib']} (request 200) -> "
          f"{m['end']['web_rss_mib']} MiB; server+workers {m['start']['server_rss_mib']} -> "
          f"{m['at_request_200']['server_rss_mib']} -> {m['end']['server_rss_mib']} MiB; growth from 200: "
          f"{m['growth_from_200_pct']} %")
    print(f"  web fds {m['start']['web_fds']} -> {m['at_request_200']['web_fds']} -> {m['end']['web_fds']}")
    print(f"  job counters {r['counters']}")
    for k in r["kills"]:
        print(f"  kill after request {k['after_request']} (t={k['t_s']} s): pid {k['pid']} running "
              f"{k['running'] or 'a job'}, {len(k['in_flight'])} requests in flight")
    print(f"  requests in flight at the kills: {r['in_flight_at_kills']}")
    for ex in r["lost_examples"]:
        print(f"  LOST: {ex}")


def stop_host(host: Host) -> int:
    host.proc.send_signal(signal.SIGTERM)
    try:
        return host.proc.wait(60)
    except subprocess.TimeoutExpired:
        os.killpg(host.proc.pid, signal.SIGKILL)
        return host.proc.wait(30)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--host", choices=["local", "ray"], default="local")
    ap.add_argument("--store", type=Path, default=REPO / "model_store")
    ap.add_argument("--workers", type=int, default=2, help="--host local: worker processes")
    ap.add_argument("--requests", type=int, default=2000)
    ap.add_argument("--max-time", type=float, default=1800, help="stop issuing requests after this many seconds")
    ap.add_argument("--concurrency", type=int, default=16)
    ap.add_argument("--kills", type=int, default=6, help="workers (model replicas) SIGKILLed during the run")
    ap.add_argument("--timeout", type=float, default=180, help="a request unanswered this long is lost (a hang)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--backoff-cap", type=float, default=5.0,
                    help="after a 503, a client waits Retry-After seconds, at most this many, before its next "
                         "request (0: no waiting, every client hammers)")
    ap.add_argument("--rss-limit", type=float, default=None,
                    help="fail if the server's RSS grows by this many percent or more from request 200 to the end")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    if not 1 <= args.concurrency <= MAX_CONCURRENCY:
        ap.error(f"--concurrency must be in [1, {MAX_CONCURRENCY}]")
    kinds = request_kinds()
    host = start_host(args.host, args.store.resolve(), args.workers)
    try:
        result = asyncio.run(soak(host, kinds, args.requests, args.max_time, args.concurrency, args.kills,
                                  args.timeout, args.seed, args.backoff_cap))
    finally:
        status = stop_host(host)
    result["exit_status"] = status
    print_report(result)
    print(f"  server exited with {status} after SIGTERM")
    if args.json:
        args.json.write_text(json.dumps(result, indent=2))
    failed = result["lost"] > 0 or status != 0
    if args.rss_limit is not None and result["memory"]["growth_from_200_pct"]["web_rss_mib"] >= args.rss_limit:
        failed = True
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
