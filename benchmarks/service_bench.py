"""Service benchmark: latency, throughput, overhead and memory of the REST service on loopback.

    python benchmarks/service_bench.py --mode prop --stereo classical --quick
    python benchmarks/service_bench.py --mode full --store model_store --workers 1 --threads 2

It renders a textured 1242x375 wide/tele pair (a fronto-parallel plane, zoom 2), then

1. loads a direct in-process pipeline with the thread count of one worker;
2. starts ``uvicorn app.main:create_app --factory`` on a free loopback port and waits for /readyz;
3. alternates a direct ``Pipeline.run``, a direct ``jobs.execute`` (decode + run + encode) and one
   request to the service, so that all three see the same background load; the differences of their
   p50s are the service's overhead (decode/encode, and HTTP + multipart + header probes + the pipe);
4. sends POST /v1/disparity (format=npy) at concurrency 1, 2, 4, 8 and reports p50/p95 latency and
   throughput per level;
5. sends 200 more requests and samples the resident memory of the server and its workers along the way.
"""

from __future__ import annotations

import argparse
import asyncio
import os
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:  # run as a script from anywhere
    sys.path.insert(0, str(REPO))


def textured_pair(hw: tuple[int, int], disparity_px: int = 6, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """wide (H, W, 3) and a tele of the same pixel count showing the centred half-size rectangle of the
    right view of a textured plane at ``disparity_px`` wide pixels."""
    H, W = hw
    rng = np.random.default_rng(seed)
    margin = 4 * disparity_px + 8
    hi = np.zeros((2 * H, 2 * W + margin, 3), np.float32)
    for scale in (2, 4, 8, 16, 32):
        small = rng.uniform(0, 255, size=(2 * H // scale + 1, (2 * W + margin) // scale + 1, 3)).astype(np.float32)
        hi += cv2.resize(small, (hi.shape[1], hi.shape[0]), interpolation=cv2.INTER_CUBIC)
    hi = np.clip(hi / 5, 0, 255).astype(np.uint8)
    wide = cv2.resize(hi[:, :2 * W], (W, H), interpolation=cv2.INTER_AREA)
    rw, rh = round(W / 2), round(H / 2)
    x0, y0 = (W - rw) // 2, (H - rh) // 2
    d = 2 * disparity_px
    crop = hi[2 * y0:2 * (y0 + rh), 2 * x0 + d:2 * (x0 + rw) + d]
    tele = cv2.resize(crop, (W, H), interpolation=cv2.INTER_AREA)
    return np.ascontiguousarray(wide), np.ascontiguousarray(tele)


def png(rgb: np.ndarray) -> bytes:
    return cv2.imencode(".png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))[1].tobytes()


def pct(values: list[float], q: float) -> float:
    return float(np.percentile(np.asarray(values), q)) if values else float("nan")


def rss_mb(root_pid: int) -> float:
    """Resident memory of a process and all its descendants, MiB (from /proc)."""
    children: dict[int, list[int]] = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f"/proc/{entry}/stat").read_text()
        except OSError:
            continue
        ppid = int(stat.rsplit(")", 1)[1].split()[1])
        children.setdefault(ppid, []).append(int(entry))
    total_kb, stack = 0, [root_pid]
    while stack:
        pid = stack.pop()
        stack.extend(children.get(pid, []))
        try:
            for line in Path(f"/proc/{pid}/status").read_text().splitlines():
                if line.startswith("VmRSS:"):
                    total_kb += int(line.split()[1])
        except OSError:
            pass
    return total_kb / 1024


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


# -- direct, in-process -------------------------------------------------------------------------------
class Direct:
    """The same work without the service: ``Pipeline.run`` and ``jobs.execute`` (decode + run + encode)
    in this process, with the thread count of one worker."""

    def __init__(self, args, wide: np.ndarray, tele: np.ndarray) -> None:
        import torch

        from app.geometry import TeleWideRig
        from app.inference import jobs
        from app.inference.pipeline import PipelineRequest

        torch.set_num_threads(args.threads)
        cv2.setNumThreads(args.threads)
        self.jobs = jobs
        self.pipeline = jobs.setup(args.store, warmup=True)
        rig = TeleWideRig.for_images(wide.shape[:2], tele.shape[:2], 2.0)
        self.req = PipelineRequest(wide, tele, rig, args.mode, args.stereo)
        self.job = jobs.DisparityJob(png(wide), png(tele), args.mode, args.stereo, jobs.Rig(2.0), "disparity", "npy")
        self.run_ms()
        self.execute_ms()

    def run_ms(self) -> float:
        t0 = time.perf_counter()
        self.pipeline.run(self.req)
        return (time.perf_counter() - t0) * 1000

    def execute_ms(self) -> float:
        t0 = time.perf_counter()
        self.jobs.execute(self.pipeline, self.job)
        return (time.perf_counter() - t0) * 1000


def interleaved(direct: Direct, base: str, url: str, body: dict, n: int) -> dict[str, list[float]]:
    """Direct run, direct execute and one HTTP request, in turn, n times: all three see the same load
    from anything else on the machine, so their difference is the service's own cost."""
    import httpx

    out: dict[str, list[float]] = {"run": [], "execute": [], "service": []}
    with httpx.Client(base_url=base, timeout=600) as client:
        for _ in range(n):
            out["run"].append(direct.run_ms())
            out["execute"].append(direct.execute_ms())
            t0 = time.perf_counter()
            r = client.post(url, files=body)
            out["service"].append((time.perf_counter() - t0) * 1000)
            if r.status_code != 200:
                raise SystemExit(f"the service answered {r.status_code}: {r.text[:500]}")
    return out


# -- through the service -------------------------------------------------------------------------------
async def load(base: str, url: str, body: dict, n: int, concurrency: int, on_done=None):
    import httpx

    latencies: list[float] = []
    statuses: dict[int, int] = {}
    counter = iter(range(n))

    async def client_loop(client):
        for _ in counter:
            t0 = time.perf_counter()
            r = await client.post(url, files=body)
            latencies.append((time.perf_counter() - t0) * 1000)
            statuses[r.status_code] = statuses.get(r.status_code, 0) + 1
            if on_done is not None:
                on_done(len(latencies))

    limits = httpx.Limits(max_connections=concurrency, max_keepalive_connections=concurrency)
    async with httpx.AsyncClient(base_url=base, timeout=600, limits=limits) as client:
        t0 = time.perf_counter()
        await asyncio.gather(*(client_loop(client) for _ in range(concurrency)))
        wall = time.perf_counter() - t0
    return latencies, statuses, wall


def stop(proc: subprocess.Popen) -> None:
    """Terminate a server process, killing it if it does not exit within a minute."""
    proc.terminate()
    try:
        proc.wait(60)
    except subprocess.TimeoutExpired:
        proc.kill()


def wait_ready(base: str, proc: subprocess.Popen, timeout_s: float = 300) -> float:
    import httpx

    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout_s:
        if proc.poll() is not None:
            raise SystemExit(f"the server exited with {proc.returncode} before it was ready")
        try:
            if httpx.get(base + "/readyz", timeout=5).status_code == 200:
                return time.monotonic() - t0
        except httpx.TransportError:
            pass
        time.sleep(0.2)
    raise SystemExit(f"the server was not ready after {timeout_s} s")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--mode", default="prop")
    ap.add_argument("--stereo", default="classical", choices=["learned", "classical"])
    ap.add_argument("--store", type=Path, default=REPO / "model_store")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--threads", type=int, default=2, help="threads per worker (and for the direct run)")
    ap.add_argument("--size", default="1242x375", help="WxH of the wide image")
    ap.add_argument("--concurrency", default="1,2,4,8")
    ap.add_argument("--requests", type=int, default=None, help="requests per concurrency level")
    ap.add_argument("--memory-requests", type=int, default=200)
    ap.add_argument("--quick", action="store_true", help="fewer requests per level")
    args = ap.parse_args(argv)
    W, H = (int(v) for v in args.size.lower().split("x"))
    levels = [int(c) for c in args.concurrency.split(",")]
    per_level = args.requests or (12 if args.quick else 40)

    wide, tele = textured_pair((H, W))
    body = {"wide": ("wide.png", png(wide), "image/png"), "tele": ("tele.png", png(tele), "image/png")}
    print(f"mode={args.mode} stereo={args.stereo} store={args.store} size={W}x{H} workers={args.workers} "
          f"threads/worker={args.threads} cpus={os.cpu_count()}")
    print(f"upload: wide {len(body['wide'][1]) / 1024:.0f} KiB + tele {len(body['tele'][1]) / 1024:.0f} KiB PNG")

    direct = Direct(args, wide, tele)  # loaded before the server starts; idle while the server runs

    port = free_port()
    base = f"http://127.0.0.1:{port}"
    env = {**os.environ, "TW_MODEL_STORE": str(args.store), "TW_WORKERS": str(args.workers),
           "TW_THREADS_PER_WORKER": str(args.threads), "TW_QUEUE_SIZE": str(max(levels) * 2),
           "TW_LOG_LEVEL": "WARNING"}
    log = tempfile.NamedTemporaryFile("w+b", prefix="service_bench_", suffix=".log", delete=False)
    proc = subprocess.Popen([sys.executable, "-m", "uvicorn", "app.main:create_app", "--factory", "--host",
                             "127.0.0.1", "--port", str(port), "--log-level", "warning", "--no-access-log"],
                            cwd=REPO, env=env, stdout=log, stderr=subprocess.STDOUT)
    try:
        ready_s = wait_ready(base, proc)
        print(f"server ready after {ready_s:.1f} s (pid {proc.pid}, log {log.name}); RSS {rss_mb(proc.pid):.0f} MiB")
        url = f"/v1/disparity?mode={args.mode}&stereo={args.stereo}&format=npy"
        asyncio.run(load(base, url, body, 3, 1))  # warm the connection path
        pairs = interleaved(direct, base, url, body, 6 if args.quick else 20)
        run50, exec50, svc50 = (pct(pairs[k], 50) for k in ("run", "execute", "service"))
        print(f"interleaved x{len(pairs['run'])}, p50: Pipeline.run {run50:.1f} ms, jobs.execute (decode + run + "
              f"encode npy) {exec50:.1f} ms, service at concurrency 1 {svc50:.1f} ms")
        print(f"service overhead over Pipeline.run: {svc50 - run50:+.1f} ms ({(svc50 / run50 - 1) * 100:+.0f} %): "
              f"decode/encode {exec50 - run50:+.1f} ms, HTTP + multipart + probes + IPC {svc50 - exec50:+.1f} ms")
        rows = []
        for c in levels:
            lat, statuses, wall = asyncio.run(load(base, url, body, max(per_level, 2 * c), c))
            rows.append((c, len(lat), pct(lat, 50), pct(lat, 95), len(lat) / wall, statuses))
        print()
        print(f"{'concurrency':>11} {'requests':>8} {'p50 ms':>9} {'p95 ms':>9} {'req/s':>7}  statuses")
        for c, n, p50, p95, rps, st in rows:
            print(f"{c:>11} {n:>8} {p50:>9.1f} {p95:>9.1f} {rps:>7.2f}  {st}")

        samples: list[tuple[int, float]] = [(0, rss_mb(proc.pid))]
        step = max(1, args.memory_requests // 10)

        def sample(done: int) -> None:
            if done % step == 0:
                samples.append((done, rss_mb(proc.pid)))

        lat, statuses, wall = asyncio.run(load(base, url, body, args.memory_requests, 2, on_done=sample))
        print()
        print(f"memory over {args.memory_requests} more requests at concurrency 2 (server + workers, MiB; "
              f"statuses {statuses}, p50 {pct(lat, 50):.1f} ms):")
        print("  " + "  ".join(f"{n}:{mb:.0f}" for n, mb in samples))
        first_half = [mb for n, mb in samples if 0 < n <= args.memory_requests // 2]
        second_half = [mb for n, mb in samples if n > args.memory_requests // 2]
        if first_half and second_half:
            print(f"  mean RSS first half {statistics.mean(first_half):.0f} MiB, second half "
                  f"{statistics.mean(second_half):.0f} MiB, growth {statistics.mean(second_half) - statistics.mean(first_half):+.0f} MiB")
    finally:
        stop(proc)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
