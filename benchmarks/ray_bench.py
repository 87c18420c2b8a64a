"""Ray Serve benchmark: the deployment with 1 and 2 model replicas beside the single-machine service
with as many workers, in one run, on loopback.

    python benchmarks/ray_bench.py --quick                      # the shipped store (mode full, or a fallback)
    python benchmarks/ray_bench.py --quick --tiny-store         # random-weight tiny nets: timing of `full` only

For each host and size it sends POST /v1/disparity (format=npy, a textured 1242x375 pair from
``service_bench``) at concurrency 1, 2, 4, 8 and reports p50/p95 latency, throughput, and the CPU time
per request of the web side (single machine: the uvicorn process; Ray: the ingress replica and the
HTTP proxy) and of the model side (the workers; the model replicas), read from /proc.

The two hosts run side by side and take turns, in rounds of 2c requests at each level (the machine
is shared with other work, so both must see the same background load). Both get the same budget: a local Ray instance with 2 CPUs (no dashboard), one CPU and one thread
per model replica, the ingress at 0 reserved CPUs; the single-machine service with TW_WORKERS=N and
one thread per worker. Queues are large enough that nothing is refused; the statuses column shows it.
"""

from __future__ import annotations

import argparse
import asyncio
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
for p in (REPO, REPO / "benchmarks"):
    if str(p) not in sys.path:  # run as a script from anywhere
        sys.path.insert(0, str(p))

from service_bench import free_port, load, pct, png, stop, textured_pair, wait_ready

APP = "tele-wide"
_TICK_S = 1 / os.sysconf("SC_CLK_TCK")


# -- CPU time of processes, from /proc --------------------------------------------------------------------
def _cpu_s(pid: int) -> float:
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return 0.0
    return (int(fields[11]) + int(fields[12])) * _TICK_S  # utime + stime


def _pids_where(pred) -> list[int]:
    out = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                cmd = Path(f"/proc/{entry}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
                ppid = int(Path(f"/proc/{entry}/stat").read_text().rsplit(")", 1)[1].split()[1])
            except OSError:
                continue
            if pred(int(entry), ppid, cmd):
                out.append(int(entry))
    return out


class CpuGroups:
    """Named groups of processes; ``delta()`` returns the CPU seconds each group used since the last call."""

    def __init__(self, groups: dict[str, list[int]]) -> None:
        self.groups = groups
        self._last = self._read()

    def _read(self) -> dict[str, float]:
        return {name: sum(_cpu_s(p) for p in pids) for name, pids in self.groups.items()}

    def delta(self) -> dict[str, float]:
        now = self._read()
        out = {k: now[k] - self._last[k] for k in now}
        self._last = now
        return out


# -- the two hosts ----------------------------------------------------------------------------------------
def start_single(store: Path, workers: int, port: int) -> subprocess.Popen:
    env = {**os.environ, "TW_MODEL_STORE": str(store), "TW_WORKERS": str(workers), "TW_THREADS_PER_WORKER": "1",
           "TW_QUEUE_SIZE": "64", "TW_LOG_LEVEL": "WARNING"}
    log = tempfile.NamedTemporaryFile("w+b", prefix="ray_bench_single_", suffix=".log", delete=False)
    return subprocess.Popen([sys.executable, "-m", "uvicorn", "app.main:create_app", "--factory", "--host", "127.0.0.1",
                             "--port", str(port), "--log-level", "warning", "--no-access-log"],
                            cwd=REPO, env=env, stdout=log, stderr=subprocess.STDOUT)


def single_groups(proc: subprocess.Popen) -> CpuGroups:
    workers = _pids_where(lambda pid, ppid, cmd: ppid == proc.pid)
    return CpuGroups({"web": [proc.pid], "model": workers})


def ray_config(store: Path, replicas: int, port: int) -> dict:
    from app.deploy import ray_serve

    config = ray_serve.read_config()
    config["http_options"] = {"host": "127.0.0.1", "port": port}
    (app,) = config["applications"]
    app["args"] = {"settings": {"model_store": str(store), "log_level": "WARNING"}}
    app.setdefault("runtime_env", {}).setdefault("env_vars", {})["TW_LOG_LEVEL"] = "WARNING"
    for dep in app["deployments"]:
        if dep["name"] == ray_serve.INGRESS_DEPLOYMENT:
            dep["ray_actor_options"]["num_cpus"] = 0
        else:
            dep.pop("autoscaling_config", None)
            dep.update(num_replicas=replicas, max_queued_requests=64)
    return config


def ray_groups() -> CpuGroups:
    def has(text):
        return lambda pid, ppid, cmd: cmd.startswith("ray::") and text in cmd

    return CpuGroups({"web": _pids_where(has("TeleWideIngress")) + _pids_where(has("ProxyActor")),
                      "model": _pids_where(has("TeleWideModel"))})


def wait_http_ready(base: str, replicas: int, timeout_s: float = 300) -> None:
    import httpx

    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            r = httpx.get(base + "/readyz", timeout=5)
            if r.status_code == 200 and sum(w["state"] == "ready" for w in r.json()["workers"]) >= replicas:
                return
        except httpx.TransportError:
            pass
        time.sleep(0.25)
    raise SystemExit(f"{base} not ready with {replicas} replicas after {timeout_s} s")


# -- measuring ---------------------------------------------------------------------------------------------
class Level:
    """One host at one concurrency, accumulated over rounds."""

    def __init__(self, host: str, size: int, c: int) -> None:
        self.host, self.size, self.c = host, size, c
        self.latencies: list[float] = []
        self.statuses: dict[int, int] = {}
        self.wall_s = 0.0
        self.cpu = {"web": 0.0, "model": 0.0}

    def run(self, base: str, url: str, body: dict, n: int, groups: CpuGroups) -> None:
        groups.delta()
        lat, statuses, wall = asyncio.run(load(base, url, body, n, self.c))
        for k, v in groups.delta().items():
            self.cpu[k] += v
        self.latencies += lat
        self.wall_s += wall
        for k, v in statuses.items():
            self.statuses[k] = self.statuses.get(k, 0) + v

    def row(self) -> tuple:
        n = len(self.latencies)
        return (self.host, self.size, self.c, n, pct(self.latencies, 50), pct(self.latencies, 95), n / self.wall_s,
                self.statuses, self.cpu["web"] * 1000 / n, self.cpu["model"] * 1000 / n)


def measure(hosts: dict[str, tuple[str, CpuGroups]], size: int, url: str, body: dict, levels: list[int],
            per_level: int) -> list[tuple]:
    """Per level, rounds of 2c requests (at least 4) with the hosts taking turns, in alternating order:
    the background load on this shared machine changes within seconds."""
    rows = []
    for c in levels:
        chunk = max(4, 2 * c)
        rounds = max(2, math.ceil(per_level / chunk))
        acc = {h: Level(h, size, c) for h in hosts}
        for r in range(rounds):
            for h in (list(hosts) if r % 2 == 0 else list(hosts)[::-1]):
                base, groups = hosts[h]
                acc[h].run(base, url, body, chunk, groups)
        for h in hosts:
            rows.append(acc[h].row())
            print(f"  {h:<6} x{size} c={c}: n={rows[-1][3]} p50 {rows[-1][4]:.0f} ms, {rows[-1][6]:.2f} req/s "
                  f"{rows[-1][7]}", flush=True)
    return rows


def choose_mode(store: Path, mode: str, stereo: str | None) -> tuple[str, str]:
    from app.inference.modes import StereoSource
    from app.inference.pipeline import Pipeline
    from app.inference.registry import ModelRegistry

    pipeline = Pipeline(ModelRegistry.load(store))
    for s in ([StereoSource(stereo)] if stereo else [pipeline.default_stereo(mode), *StereoSource]):
        ok, reason = pipeline.availability(mode, s)
        if ok:
            return mode, s.value
    print(f"NOTE: mode {mode!r} cannot run with the store {store} ({reason}); measuring prop with classical "
          "stereo instead (no trained model needed). Use --tiny-store to time `full` with random weights.")
    return "prop", "classical"


def write_tiny_store(folder: Path) -> Path:
    """Every network in its tiny profile with random weights: for timing the `full` pipeline's
    plumbing only (its numbers are not those of the paper profile)."""
    import torch

    from app.inference.model_store import Preprocessing, save_model
    from app.nets.registry import NETWORKS, build_network, network_config

    torch.manual_seed(0)
    for name in NETWORKS:
        config = network_config(name, "tiny").to_dict()
        save_model(folder, name, "0.0.0-bench", build_network(name, config), name, "tiny", config,
                   Preprocessing(work_width=160, maxdisp=int(config["maxdisp"]),
                                 input_multiple=int(config["input_multiple"])),
                   training={"data": "none: random initialisation, BENCHMARK ONLY"},
                   notes="Written by benchmarks/ray_bench.py --tiny-store; random weights, timing only.")
    return folder


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--mode", default="full")
    ap.add_argument("--stereo", default=None, choices=["learned", "classical"])
    ap.add_argument("--store", type=Path, default=REPO / "model_store")
    ap.add_argument("--tiny-store", action="store_true", help="random-weight tiny nets in a temp folder (timing only)")
    ap.add_argument("--sizes", default="1,2", help="model replicas (Ray) = workers (single machine)")
    ap.add_argument("--size", default="1242x375", help="WxH of the wide image")
    ap.add_argument("--concurrency", default="1,2,4,8")
    ap.add_argument("--requests", type=int, default=None, help="requests per concurrency level")
    ap.add_argument("--quick", action="store_true", help="fewer requests per level")
    args = ap.parse_args(argv)
    import ray

    from app.deploy import ray_serve

    W, H = (int(v) for v in args.size.lower().split("x"))
    levels = [int(c) for c in args.concurrency.split(",")]
    sizes = [int(s) for s in args.sizes.split(",")]
    per_level = args.requests or (12 if args.quick else 48)
    tmp = tempfile.TemporaryDirectory(prefix="ray_bench_")
    store = write_tiny_store(Path(tmp.name)) if args.tiny_store else args.store.resolve()
    mode, stereo = choose_mode(store, args.mode, args.stereo)
    wide, tele = textured_pair((H, W))
    body = {"wide": ("wide.png", png(wide), "image/png"), "tele": ("tele.png", png(tele), "image/png")}
    url = f"/v1/disparity?mode={mode}&stereo={stereo}&format=npy"
    load0 = os.getloadavg()
    print(f"mode={mode} stereo={stereo} store={store}{' (tiny, random weights: timing only)' if args.tiny_store else ''} "
          f"size={W}x{H} cpus={os.cpu_count()} ray={ray.__version__}")
    print(f"upload: wide {len(body['wide'][1]) / 1024:.0f} KiB + tele {len(body['tele'][1]) / 1024:.0f} KiB PNG; "
          f"load average at start {load0[0]:.2f} {load0[1]:.2f} {load0[2]:.2f}")

    # Both hosts run side by side (the idle one costs next to nothing) and take turns at every level, in
    # alternating order, so that both see the same background load; the machine is shared.
    rows: list[tuple] = []
    ray.init(address="local", num_cpus=2, include_dashboard=False, namespace="serve",
             object_store_memory=256 * 1024 ** 2, log_to_driver=False)
    ray_base = f"http://127.0.0.1:{free_port()}"
    try:
        for n in sizes:
            t0 = time.monotonic()
            ray_serve.deploy(ray_config(store, n, int(ray_base.rsplit(":", 1)[1])))
            wait_http_ready(ray_base, n)
            print(f"Ray Serve with {n} model replica(s) ready after {time.monotonic() - t0:.1f} s", flush=True)
            port = free_port()
            single_base = f"http://127.0.0.1:{port}"
            proc = start_single(store, n, port)
            try:
                wait_ready(single_base, proc)
                hosts = {"single": (single_base, single_groups(proc)), "ray": (ray_base, ray_groups())}
                for base, _ in hosts.values():
                    asyncio.run(load(base, url, body, 2 * n, n))  # warm connections and every replica
                rows += measure(hosts, n, url, body, levels, per_level)
            finally:
                stop(proc)
    finally:
        from ray import serve

        try:
            serve.shutdown()
        finally:
            ray.shutdown()
            tmp.cleanup()

    rows.sort(key=lambda r: (r[0] != "single", r[1], r[2]))
    load1 = os.getloadavg()
    print()
    print(f"{'host':<7}{'size':>5}{'conc':>6}{'n':>5}{'p50 ms':>9}{'p95 ms':>9}{'req/s':>8}"
          f"{'web CPU ms/req':>16}{'model CPU ms/req':>18}  statuses")
    for host, size, c, n, p50, p95, rps, st, web, model in rows:
        print(f"{host:<7}{size:>5}{c:>6}{n:>5}{p50:>9.0f}{p95:>9.0f}{rps:>8.2f}{web:>16.1f}{model:>18.1f}  {st}")
    print(f"size: model replicas (ray) or worker processes (single); load average at end "
          f"{load1[0]:.2f} {load1[1]:.2f} {load1[2]:.2f} on {os.cpu_count()} cores")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
