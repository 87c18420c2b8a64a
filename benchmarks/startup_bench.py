"""Start-up and stop of the service as an operator meets them, on either host.

    python benchmarks/startup_bench.py --host local            # idle machine
    python benchmarks/startup_bench.py --host local --busy     # one core kept busy by another process
    python benchmarks/startup_bench.py --host ray --busy
    ray start --head --num-cpus 2 && python benchmarks/startup_bench.py --host ray --ray-address auto --port 8765; ray stop

For each of ``--repeat`` runs it starts ``python -m app serve`` (``--engine ray`` with a local Ray
instance of its own, or on the running cluster of ``--ray-address``: what a new deployment, or a
replica scaled up, costs where the cluster is up already, as on KubeRay) on a loopback port, polls /readyz every 100 ms and records when it first answers
200, counted from the moment the process was started. It then sends ``--requests`` requests in turn
(mode full, stereo classical, a textured 1242x375 pair, format npy) and reports the first one after
ready against the tenth, sends SIGTERM to the server's process group and times the exit.

Where the seconds went comes from the service's own logs: the web process's (app import, model
registry) and the worker's or replica's "worker ready" / "pipeline set up" lines (interpreter start,
imports, torch and OpenCV, model load and sha256, warm-up runs).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx

sys.path.insert(0, str(Path(__file__).resolve().parent))
from contention_bench import HW, Spinner  # noqa: E402
from service_bench import REPO, free_port, png, textured_pair  # noqa: E402

_JSON = re.compile(r"\{\"ts\".*\}")


def log_events(text: str) -> list[dict]:
    out = []
    for line in text.splitlines():
        m = _JSON.search(line)
        if m:
            try:
                out.append(json.loads(m.group(0)))
            except ValueError:
                pass
    return out


def tree_cpu_s(root: int) -> float:
    """CPU seconds (user + system) used so far by a process and everything below it, the exited children
    it has reaped included: what the start-up cost, whatever the other load on the machine."""
    parents: dict[int, list[int]] = {}
    stats: dict[int, list[str]] = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                fields = Path(f"/proc/{entry}/stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            stats[int(entry)] = fields
            parents.setdefault(int(fields[1]), []).append(int(entry))
    tick = os.sysconf("SC_CLK_TCK")
    total, todo = 0.0, [root]
    while todo:
        pid = todo.pop()
        f = stats.get(pid)
        if f is not None:
            total += sum(int(v) for v in f[11:15]) / tick  # utime, stime, cutime, cstime
        todo += parents.get(pid, [])
    return total


def one_run(args, body: dict) -> dict:
    # Serve binds its proxy once per cluster: on a running cluster every run must use the same port
    port = args.port or free_port()
    log = Path(tempfile.mkdtemp(prefix="tw-startup-")) / "server.log"
    env = {**os.environ, "TW_MODEL_STORE": str(args.store), "TW_LOG_LEVEL": "INFO"}
    cmd = [sys.executable, "-m", "app", "serve", "--host", "127.0.0.1", "--port", str(port)]
    if args.host == "ray":
        cmd[4:4] = ["--engine", "ray"]
        env["RAY_ADDRESS"] = args.ray_address
    base = f"http://127.0.0.1:{port}"
    t0 = time.monotonic()
    proc = subprocess.Popen(cmd, cwd=REPO, env=env, start_new_session=True, stdout=subprocess.DEVNULL,
                            stderr=log.open("w"))
    try:
        with httpx.Client(base_url=base, timeout=600) as client:
            while True:
                if proc.poll() is not None:
                    raise SystemExit(f"the server exited with {proc.returncode}: {log.read_text()[-2000:]}")
                try:
                    if client.get("/readyz", timeout=5).status_code == 200:
                        break
                except httpx.TransportError:
                    pass
                time.sleep(0.1)  # a probe ten times a second: finer than any orchestrator's, yet cheap
            ready_s = time.monotonic() - t0
            ready_cpu_s = tree_cpu_s(proc.pid)
            url = "/v1/disparity?mode=full&stereo=classical&format=npy"
            ms = []
            for _ in range(args.requests):
                t1 = time.perf_counter()
                r = client.post(url, files=body)
                ms.append((time.perf_counter() - t1) * 1000)
                if r.status_code != 200:
                    raise SystemExit(f"{r.status_code}: {r.text[:300]}")
        t_stop = time.monotonic()
        os.killpg(proc.pid, signal.SIGTERM)
        status = proc.wait(60)
        stop_s = time.monotonic() - t_stop
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(30)
    events = log_events(log.read_text())
    worker = next((e for e in events if e.get("msg", "").startswith("worker") and "since_process_start_ms" in e), {})
    setup = next((e for e in events if e.get("msg") == "pipeline set up"), {})
    return {"ready_s": round(ready_s, 2), "cpu_to_ready_s": round(ready_cpu_s, 1), "first_ms": round(ms[0], 1),
            "tenth_ms": round(ms[9], 1) if len(ms) >= 10 else None,
            "median_2_to_n_ms": round(statistics.median(ms[1:]), 1) if len(ms) > 1 else None,
            "stop_s": round(stop_s, 2), "exit_status": status,
            "worker": {k: v for k, v in worker.items() if k.endswith("_ms") or k == "threads"},
            "setup": {k: v for k, v in setup.items() if k.endswith("_ms")},
            "load_average_1m": round(os.getloadavg()[0], 2)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--host", choices=["local", "ray"], default="local")
    ap.add_argument("--busy", action="store_true", help="keep one core busy with another process meanwhile")
    ap.add_argument("--ray-address", default="local",
                    help="with --host ray: 'local' starts a Ray instance per run; 'auto' or an address uses that cluster")
    ap.add_argument("--port", type=int, default=0, help="0: a free port per run (give one with --ray-address)")
    ap.add_argument("--store", type=Path, default=REPO / "model_store")
    ap.add_argument("--requests", type=int, default=10)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    wide, tele = textured_pair(HW)
    body = {"wide": ("wide.png", png(wide), "image/png"), "tele": ("tele.png", png(tele), "image/png")}
    rows = []
    for i in range(args.repeat):
        if args.busy:
            with Spinner():
                row = one_run(args, body)
        else:
            row = one_run(args, body)
        rows.append(row)
        print(f"{args.host} {'one core busy' if args.busy else 'idle'} run {i + 1}: ready {row['ready_s']} s "
              f"({row['cpu_to_ready_s']} CPU-s), "
              f"first request {row['first_ms']} ms, tenth {row['tenth_ms']} ms (median 2..n "
              f"{row['median_2_to_n_ms']} ms), stop {row['stop_s']} s (exit {row['exit_status']}), load average "
              f"{row['load_average_1m']}\n    worker: {row['worker']}\n    setup: {row['setup']}", flush=True)
    if args.json:
        args.json.write_text(json.dumps(rows, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
