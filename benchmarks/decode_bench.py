"""JPEG decoding at phone size: Pillow against OpenCV, and libjpeg's reduced-size decoding.

    python benchmarks/decode_bench.py                 # a 4000x3000 JPEG (quality 92), 2 threads
    python benchmarks/decode_bench.py --size 4032x3024 --runs 9

Both libraries wrap the same libjpeg-turbo here (Pillow-SIMD is not available). The rows: the full decode
to RGB with each (OpenCV decodes to BGR; the conversion is counted), the service's decoder
(:func:`app.imaging.decode_image`), the reduced decodes (Pillow's ``draft``, OpenCV's
``IMREAD_REDUCED_COLOR_*``) at 1/2, 1/4 and 1/8, and, for scale, the area resize of the full image to the
0.5-MP working grid. Median milliseconds of ``--runs`` after a warm-up, and a ratio to SGBM-3WAY at
1242x375 timed in the same run (benchmarks/size_bench.py's yardstick).
"""

from __future__ import annotations

import argparse
import io
import statistics
import sys
import time
from pathlib import Path

import cv2
import numpy as np

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:  # run as a script from anywhere
    sys.path.insert(0, str(REPO))

from benchmarks.service_bench import textured_pair  # noqa: E402
from benchmarks.size_bench import Yardstick  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    from PIL import Image

    from app.imaging import decode_image

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--size", default="4000x3000", help="WxH of the JPEG")
    ap.add_argument("--runs", type=int, default=7)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args(argv)
    W, H = (int(v) for v in args.size.lower().split("x"))
    yardstick = Yardstick(args.threads)
    wide, _ = textured_pair((H, W))
    data = cv2.imencode(".jpg", cv2.cvtColor(wide, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, 92])[1].tobytes()
    buf = np.frombuffer(data, np.uint8)

    def pillow(scale: int = 1):
        def run():
            with Image.open(io.BytesIO(data)) as img:
                if scale > 1:
                    img.draft("RGB", (W // scale, H // scale))
                img.load()
                return np.asarray(img.convert("RGB"))
        return run

    def opencv(flag: int):
        return lambda: cv2.cvtColor(cv2.imdecode(buf, flag | cv2.IMREAD_IGNORE_ORIENTATION), cv2.COLOR_BGR2RGB)

    rows = [("Pillow, full size", pillow()), ("OpenCV, full size (+ BGR to RGB)", opencv(cv2.IMREAD_COLOR)),
            ("app.imaging.decode_image", lambda: decode_image(data))]
    for k, flag in ((2, cv2.IMREAD_REDUCED_COLOR_2), (4, cv2.IMREAD_REDUCED_COLOR_4), (8, cv2.IMREAD_REDUCED_COLOR_8)):
        rows += [(f"Pillow draft, 1/{k}", pillow(k)), (f"OpenCV IMREAD_REDUCED_COLOR_{k}", opencv(flag))]
    rows.append(("area resize of the full image to 816x612", lambda: cv2.resize(wide, (816, 612),
                                                                                 interpolation=cv2.INTER_AREA)))
    print(f"{W}x{H} JPEG, quality 92, {len(data) / 2 ** 20:.1f} MiB; same pixels from Pillow and OpenCV: "
          f"{np.array_equal(pillow()(), opencv(cv2.IMREAD_COLOR)())}")
    results = []
    for name, fn in rows:
        out = fn()
        times = []
        for _ in range(args.runs):
            yardstick.time()
            t0 = time.perf_counter()
            fn()
            times.append(time.perf_counter() - t0)
        results.append((name, out.shape, statistics.median(times)))
    yard = yardstick.median_s
    print(f"SGBM-3WAY 1242x375: {yard * 1000:.1f} ms (median of {len(yardstick.samples)} runs in this run)\n")
    print(f"{'decoder':>44} {'output':>14} {'ms':>8} {'x SGBM':>7}")
    for name, shape, t in results:
        print(f"{name:>44} {shape[1]:>7}x{shape[0]:<6} {t * 1000:>8.1f} {t / yard:>7.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
