"""Size benchmark: the service at phone sizes, over real HTTP, against SGBM-3WAY at 1242x375.

    python benchmarks/size_bench.py                      # 0.3, 1, 3 and 12 MP, 3 requests each
    python benchmarks/size_bench.py --sizes 12 --runs 5 --json size_bench.json

It starts ``uvicorn app.main:create_app --factory`` (one worker, ``--threads`` threads, the shipped store,
default settings unless ``--work-pixels`` is given) and, for each size, sends a phone-style pair as JPEG
(quality 92): the wide image at that many megapixels (4:3) and a 2x tele with the same pixel count, cut from
a real room of the train split (``--scene`` in ``--root``; a textured plane when the folder is absent).
Per size it reports the median latency of ``POST /v1/disparity`` (the defaults: mode auto, stereo classical,
format png16) and of ``POST /v1/bokeh`` (focused on the centre), the median of each stage the service reports
in Server-Timing, the working size it answered with (X-Work-Size), and the worker's peak resident memory
(VmHWM of the worker process: sizes run smallest first, so each row's peak includes every size before it).
``--kitti`` adds ``mode=full`` on a 1242x375 KITTI frame (the real validation split's colour frame, built
as the evaluation builds it; the issue's ``full`` target).

Every figure is printed in seconds and as a ratio to OpenCV StereoSGBM-3WAY on a 1242x375 grey pair
(numDisparities 128, blockSize 5), timed in this process seven times before and after the requests and once
before each request, while the server is idle: the machine is shared, and a ratio to a yardstick timed in
the same run (the median of all its runs) is what compares.
"""

from __future__ import annotations

import argparse
import json
import math
import os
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

from benchmarks.service_bench import free_port, stop, textured_pair, wait_ready  # noqa: E402

YARDSTICK_HW = (375, 1242)


class Yardstick:
    """OpenCV StereoSGBM-3WAY (numDisparities 128, blockSize 5, P1/P2 = 8/32 x 3 x 25) on a textured
    1242x375 grey pair, with ``threads`` OpenCV threads; :meth:`time` runs it once and keeps the seconds."""

    def __init__(self, threads: int = 2) -> None:
        cv2.setNumThreads(threads)
        wide, _ = textured_pair(YARDSTICK_HW)
        self.left = cv2.cvtColor(wide, cv2.COLOR_RGB2GRAY)
        self.right = np.ascontiguousarray(np.roll(self.left, -8, axis=1))
        bs = 5
        self.matcher = cv2.StereoSGBM.create(0, 128, bs, P1=8 * 3 * bs * bs, P2=32 * 3 * bs * bs,
                                             mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY)
        self.matcher.compute(self.left, self.right)
        self.samples: list[float] = []

    def time(self, runs: int = 1) -> float:
        for _ in range(runs):
            t0 = time.perf_counter()
            self.matcher.compute(self.left, self.right)
            self.samples.append(time.perf_counter() - t0)
        return self.samples[-1]

    @property
    def median_s(self) -> float:
        return statistics.median(self.samples)


def phone_pair(megapixels: float, root: Path, scene: str) -> tuple[np.ndarray, np.ndarray, str]:
    """A 4:3 wide image of ``megapixels`` and a 2x tele of the same pixel count (the centred half of the right
    view), from a real room when ``root/scene`` exists, else a textured plane."""
    w = int(round(math.sqrt(megapixels * 1e6 * 4 / 3)))
    w -= w % 4
    h = w * 3 // 4
    folder = root / scene
    if not (folder / "left.png").exists():
        wide, tele = textured_pair((h, w), disparity_px=max(2, w // 200))
        return wide, tele, "a textured plane"
    views = []
    for name in ("left.png", "right.png"):
        img = cv2.cvtColor(cv2.imread(str(folder / name), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
        H, W = img.shape[:2]
        cw = min(W, H * 4 // 3)  # the centred 4:3 crop
        views.append(img[:, (W - cw) // 2:(W - cw) // 2 + cw][: cw * 3 // 4])
    left, right = views
    H, W = left.shape[:2]
    y0, x0 = (H - H // 2) // 2, (W - W // 2) // 2
    wide = cv2.resize(left, (w, h), interpolation=cv2.INTER_CUBIC)
    tele = cv2.resize(right[y0:y0 + H // 2, x0:x0 + W // 2], (w, h), interpolation=cv2.INTER_CUBIC)
    return wide, tele, f"{scene} (4:3 crop, bicubic)"


def kitti_pair(root: Path) -> tuple[np.ndarray, np.ndarray, str] | None:
    """The real validation split's colour KITTI frame as the evaluation builds it (tele: the right view's
    centred half, at its own pixels), or None without the folder."""
    if not (root / "kitti2015_000005" / "left.png").exists():
        return None
    from app.training.realstereo import read_real_scene, read_scene_table

    scene = {s.name: s for s in read_scene_table(root)}["kitti2015_000005"]
    sample = read_real_scene(root, scene)
    return sample.wide, sample.tele, "kitti2015_000005, tele = the right view's centred half"


def jpeg(rgb: np.ndarray) -> bytes:
    return cv2.imencode(".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, 92])[1].tobytes()


def server_timing(header: str) -> dict[str, float]:
    """{stage: seconds} from a Server-Timing header."""
    out = {}
    for part in header.split(","):
        name, _, dur = part.strip().partition(";dur=")
        if dur:
            out[name] = float(dur) / 1000
    return out


def worker_peak_mib(base: str) -> float:
    """The peak resident memory (VmHWM) of the service's worker processes, MiB (the largest of them)."""
    import httpx

    pids = [w["pid"] for w in httpx.get(base + "/readyz", timeout=10).json().get("workers", []) if w.get("pid")]
    peaks = []
    for pid in pids:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                peaks.append(int(line.split()[1]) / 1024)
    return max(peaks) if peaks else float("nan")


def measure(client, url: str, body: dict, runs: int, yardstick: Yardstick) -> dict:
    """Median latency and per-stage Server-Timing over ``runs`` requests (after one warm-up); the yardstick
    runs once before each request, while the server is idle, so both see the same machine."""
    latencies, stages, headers = [], {}, None
    for i in range(runs + 1):
        yardstick.time()
        t0 = time.perf_counter()
        r = client.post(url, files=body)
        dt = time.perf_counter() - t0
        if r.status_code != 200:
            raise SystemExit(f"{url} answered {r.status_code}: {r.text[:500]}")
        if i == 0:
            continue
        latencies.append(dt)
        headers = r.headers
        for k, v in server_timing(r.headers.get("server-timing", "")).items():
            stages.setdefault(k, []).append(v)
    return {"latency_s": statistics.median(latencies), "latencies_s": latencies,
            "stages_s": {k: statistics.median(v) for k, v in stages.items()},
            "work_size": headers.get("x-work-size"), "mode": headers.get("x-fusion-mode")}


def main(argv: list[str] | None = None) -> int:
    import httpx

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", default="0.3,1,3,12", help="megapixels of the wide image, comma-separated")
    ap.add_argument("--runs", type=int, default=3, help="timed requests per size and route (after a warm-up)")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--store", type=Path, default=None, help="default: the --repo checkout's model_store")
    ap.add_argument("--root", type=Path, default=REPO.parent / "shared" / "realstereo")
    ap.add_argument("--scene", default="middeval3Q_Playtable", help="a room of the real train split")
    ap.add_argument("--work-pixels", type=int, default=None, help="TW_WORK_PIXELS for the server")
    ap.add_argument("--no-kitti", dest="kitti", action="store_false", help="skip the 1242x375 full row")
    ap.add_argument("--repo", type=Path, default=REPO,
                    help="the checkout whose service runs (e.g. another worktree, to compare branches)")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    sizes = [float(v) for v in args.sizes.split(",") if v]

    yardstick = Yardstick(args.threads)
    yard_before = statistics.median(yardstick.time() for _ in range(7))
    print(f"SGBM-3WAY 1242x375 (yardstick): {yard_before:.3f} s; cpus {os.cpu_count()}, load average "
          f"{os.getloadavg()[0]:.1f}")
    port = free_port()
    base = f"http://127.0.0.1:{port}"
    env = {**os.environ, "TW_MODEL_STORE": str(args.store or args.repo / "model_store"), "TW_WORKERS": "1",
           "TW_THREADS_PER_WORKER": str(args.threads), "TW_LOG_LEVEL": "WARNING", "TW_REQUEST_TIMEOUT_S": "600"}
    if args.work_pixels is not None:
        env["TW_WORK_PIXELS"] = str(args.work_pixels)
    log = tempfile.NamedTemporaryFile("w+b", prefix="size_bench_", suffix=".log", delete=False)
    proc = subprocess.Popen([sys.executable, "-m", "uvicorn", "app.main:create_app", "--factory", "--host",
                             "127.0.0.1", "--port", str(port), "--log-level", "warning", "--no-access-log"],
                            cwd=args.repo, env=env, stdout=log, stderr=subprocess.STDOUT)
    rows = []
    try:
        wait_ready(base, proc)
        print(f"server ready (log {log.name}); worker peak RSS {worker_peak_mib(base):.0f} MiB")
        with httpx.Client(base_url=base, timeout=900) as client:
            cases = [(f"{mp:g} MP", *phone_pair(mp, args.root, args.scene), "") for mp in sizes]
            kitti = kitti_pair(args.root) if args.kitti else None
            if kitti is not None:
                cases.insert(0, ("1242x375 full", *kitti, "mode=full&"))
            for label, wide, tele, source, extra in cases:
                body = {"wide": ("wide.jpg", jpeg(wide), "image/jpeg"), "tele": ("tele.jpg", jpeg(tele), "image/jpeg")}
                H, W = wide.shape[:2]
                disp = measure(client, f"/v1/disparity?{extra}", body, args.runs, yardstick)
                bokeh = measure(client, f"/v1/bokeh?{extra}focus_x={W // 2}&focus_y={H // 2}", body, args.runs,
                                yardstick)
                rows.append({"case": label, "size": f"{W}x{H}", "source": source,
                             "upload_mib": sum(len(v[1]) for v in body.values()) / 2 ** 20,
                             "disparity": disp, "bokeh": bokeh, "worker_peak_mib": worker_peak_mib(base)})
                print(f"{label}: {W}x{H} ({source}) done: disparity {disp['latency_s']:.2f} s, bokeh "
                      f"{bokeh['latency_s']:.2f} s", flush=True)
    finally:
        stop(proc)
    yard_after = statistics.median(yardstick.time() for _ in range(7))
    yard = yardstick.median_s
    print(f"\nSGBM-3WAY 1242x375: {yard_before:.3f} s before, {yard_after:.3f} s after, {yard:.3f} s the median of "
          f"all {len(yardstick.samples)} runs (one before each request); ratios below are to it. Load average "
          f"{os.getloadavg()[0]:.1f}.\n")
    print(f"{'case':>14} {'size':>10} {'work':>9} {'mode':>5} {'disparity':>17} {'bokeh':>17} {'peak RSS':>9}")
    for r in rows:
        d, b = r["disparity"], r["bokeh"]
        print(f"{r['case']:>14} {r['size']:>10} {d['work_size'] or '-':>9} {d['mode']:>5} "
              f"{d['latency_s']:>7.2f} s {d['latency_s'] / yard:>5.1f}x "
              f"{b['latency_s']:>7.2f} s {b['latency_s'] / yard:>5.1f}x {r['worker_peak_mib']:>6.0f} MiB")
    print("\nstages (Server-Timing, median s and x SGBM-3WAY):")
    for r in rows:
        for route in ("disparity", "bokeh"):
            st = r[route]["stages_s"]
            print(f"  {r['case']:>14} {route:>9}: " + ", ".join(f"{k} {v:.3f} ({v / yard:.1f}x)" for k, v in st.items()))
    if args.json:
        args.json.write_text(json.dumps({"yardstick_s": yard, "yardstick_samples_s": yardstick.samples, "rows": rows},
                                        indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
