"""How much slower ``full`` gets when another process keeps one core busy, and where that comes from.

    python benchmarks/contention_bench.py                 # the service over HTTP, idle vs one core busy
    python benchmarks/contention_bench.py --direct        # the engine in-process, one config per process

The busy core is a pure-Python loop in a process of its own (``while True: pass``), as a noisy neighbour
or a co-scheduled pod would be. Rounds alternate idle and busy, so both see the same background load
from anything else on the machine; medians of ``--runs`` per round are reported with the load average.

``--direct`` times ``Pipeline.run`` (mode full, stereo classical, a textured 1242x375 pair) in a fresh
process per configuration, to separate the causes: the thread count, the wait policy of torch's
OpenMP pool (libgomp spins before it sleeps; PASSIVE sleeps at once), OpenBLAS's own thread pool
(numpy and scipy load it sized to the machine) and OpenCV's busy-waiting pool. ``before`` is the old
worker (threads from the setting, nothing else limited); ``after`` is
:func:`app.inference.cpu_budget.thread_environment`.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from service_bench import REPO, free_port, png, stop, textured_pair, wait_ready  # noqa: E402

HW = (375, 1242)
# name -> (threads, environment): the configurations --direct compares.
_PASSIVE = {"OMP_WAIT_POLICY": "PASSIVE"}
_BLAS1 = {"OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
_CV_SLEEP = {"OPENCV_THREAD_POOL_ACTIVE_WAIT_WORKER": "0", "OPENCV_THREAD_POOL_ACTIVE_WAIT_MAIN": "0",
             "OPENCV_THREAD_POOL_ACTIVE_WAIT_PAUSE_LIMIT": "0"}
CONFIGS = {
    "before: 2 threads": (2, {}),
    "2 threads + passive OpenMP": (2, _PASSIVE),
    "2 threads + BLAS 1 thread": (2, _BLAS1),
    "2 threads + OpenCV sleeps": (2, _CV_SLEEP),
    "2 threads + GOMP_SPINCOUNT=10000": (2, {"GOMP_SPINCOUNT": "10000"}),
    "2 threads + GOMP_SPINCOUNT=100000": (2, {"GOMP_SPINCOUNT": "100000"}),
    "after: 2 threads, thread_environment": (2, {**_PASSIVE, **_BLAS1, **_CV_SLEEP}),
    # a short spin before sleeping, on top of passive waiting (GOMP_SPINCOUNT overrides PASSIVE)
    **{f"passive + BLAS 1 + OpenCV sleeps, spin {n}": (2, {**_PASSIVE, **_BLAS1, **_CV_SLEEP, "GOMP_SPINCOUNT": str(n)})
       for n in (0, 3000, 10000, 30000)},
    "1 thread, thread_environment": (1, {**_PASSIVE, **_BLAS1, **_CV_SLEEP}),
}

_DIRECT = r"""
import os, sys, json, time, statistics
sys.path.insert(0, {bench!r})
threads = {threads}
import cv2, torch
torch.set_num_threads(threads)
cv2.setNumThreads(threads)
from service_bench import textured_pair
from app.geometry import TeleWideRig
from app.inference.pipeline import Pipeline, PipelineRequest
from app.inference.registry import ModelRegistry
wide, tele = textured_pair({hw})
p = Pipeline(ModelRegistry.load({store!r}))
req = PipelineRequest(wide, tele, TeleWideRig.for_images(wide.shape[:2], tele.shape[:2], 2.0), {mode!r}, "classical")
p.run(req)
print("READY", flush=True)
for line in sys.stdin:
    ms = []
    for _ in range(int(line)):
        t0 = time.perf_counter(); p.run(req); ms.append((time.perf_counter() - t0) * 1000)
    print(json.dumps(ms), flush=True)
"""


class Spinner:
    """One core kept busy by another process."""

    def __enter__(self):
        self.proc = subprocess.Popen([sys.executable, "-c", "while True: pass"])
        time.sleep(0.5)
        return self

    def __exit__(self, *exc):
        self.proc.kill()
        self.proc.wait()


def rounds(measure, runs: int, n_rounds: int) -> dict[str, list[float]]:
    """``n_rounds`` times: ``runs`` measurements idle, then ``runs`` with one core busy."""
    out: dict[str, list[float]] = {"idle": [], "busy": []}
    for _ in range(n_rounds):
        out["idle"] += measure(runs)
        with Spinner():
            out["busy"] += measure(runs)
    return out


def summary(name: str, ms: dict[str, list[float]]) -> dict:
    idle, busy = statistics.median(ms["idle"]), statistics.median(ms["busy"])
    row = {"name": name, "idle_ms": round(idle, 1), "busy_ms": round(busy, 1), "ratio": round(busy / idle, 2),
           "n": len(ms["idle"]), "load_average_1m": round(os.getloadavg()[0], 2)}
    print(f"{name:40s} idle {idle:8.1f} ms   one core busy {busy:8.1f} ms   x{busy / idle:5.2f}   "
          f"(n={row['n']} each, load average {row['load_average_1m']})", flush=True)
    return row


def direct(args) -> list[dict]:
    """Every configuration in a process of its own, all loaded first; then each round times every one of
    them idle, then every one with the busy core, so that all see the same background load."""
    procs = {}
    chosen = {name: c for name, c in CONFIGS.items() if not args.configs or any(k in name for k in args.configs)}
    for name, (threads, extra) in chosen.items():
        env = {k: v for k, v in os.environ.items() if not k.startswith(("OMP_", "OPENBLAS_", "MKL_", "OPENCV_THREAD"))}
        env.update(extra)
        code = _DIRECT.format(bench=str(Path(__file__).resolve().parent), threads=threads, hw=HW,
                              store=str(args.store), mode=args.mode)
        procs[name] = subprocess.Popen([sys.executable, "-c", code], cwd=REPO, env=env, text=True,
                                       stdin=subprocess.PIPE, stdout=subprocess.PIPE)
    for proc in procs.values():
        assert proc.stdout.readline().strip() == "READY"

    def measure(proc: subprocess.Popen, n: int) -> list[float]:
        proc.stdin.write(f"{n}\n")
        proc.stdin.flush()
        return json.loads(proc.stdout.readline())

    ms = {name: {"idle": [], "busy": []} for name in procs}
    for _ in range(args.rounds):
        for name, proc in procs.items():
            ms[name]["idle"] += measure(proc, args.runs)
        with Spinner():
            for name, proc in procs.items():
                ms[name]["busy"] += measure(proc, args.runs)
    for proc in procs.values():
        proc.stdin.close()
        proc.wait(60)
    return [summary(name, m) for name, m in ms.items()]


def service(args) -> list[dict]:
    import httpx

    wide, tele = textured_pair(HW)
    body = {"wide": ("wide.png", png(wide), "image/png"), "tele": ("tele.png", png(tele), "image/png")}
    url = f"/v1/disparity?mode={args.mode}&stereo=classical&format=npy"
    port = free_port()
    env = {**os.environ, "TW_MODEL_STORE": str(args.store), "TW_LOG_LEVEL": "WARNING"}
    if args.threads:
        env["TW_THREADS_PER_WORKER"] = str(args.threads)
    proc = subprocess.Popen([sys.executable, "-m", "app", "serve", "--host", "127.0.0.1", "--port", str(port),
                             "--log-level", "warning"], cwd=REPO, env=env, start_new_session=True)
    try:
        base = f"http://127.0.0.1:{port}"
        wait_ready(base, proc)
        with httpx.Client(base_url=base, timeout=600) as client:
            def measure(n: int) -> list[float]:
                ms = []
                for _ in range(n):
                    t0 = time.perf_counter()
                    r = client.post(url, files=body)
                    ms.append((time.perf_counter() - t0) * 1000)
                    if r.status_code != 200:
                        raise SystemExit(f"{r.status_code}: {r.text[:300]}")
                return ms

            measure(2)
            label = f"service, {args.mode} 1242x375 over HTTP, threads {args.threads or 'auto'}"
            return [summary(label, rounds(measure, args.runs, args.rounds))]
    finally:
        stop(proc)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--direct", action="store_true", help="the engine in-process, per thread configuration")
    ap.add_argument("--store", type=Path, default=REPO / "model_store")
    ap.add_argument("--mode", default="full")
    ap.add_argument("--threads", type=int, default=None, help="service: TW_THREADS_PER_WORKER (default: auto)")
    ap.add_argument("--runs", type=int, default=5, help="requests per round and condition")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--configs", type=lambda v: [k for k in v.split(",") if k], default=[],
                    help="--direct: only the configurations whose name contains one of these (comma-separated)")
    args = ap.parse_args(argv)
    rows = direct(args) if args.direct else service(args)
    if args.json:
        args.json.write_text(json.dumps(rows, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
