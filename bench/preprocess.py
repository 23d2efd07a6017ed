"""Time the portrait preprocessing per stage on a 512×512 portrait, 2 threads.

    python bench/preprocess.py [--runs 30] [--photo PATH] [--analysis-size 512]

Runs `service.preprocess.preprocess` on the photo (default: scikit-image's astronaut,
a real 512×512 portrait, as JPEG bytes) after a warm-up, with OpenCV and onnxruntime on 2
threads, and prints the median and 90th percentile of every stage in milliseconds, ending
with `total: <ms> ms` (the median of the per-run totals). CPU time per run is printed too:
on a shared machine the wall time includes waiting for the cores.
"""

from __future__ import annotations

import argparse
import io
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import cv2  # noqa: E402
import numpy as np  # noqa: E402


def portrait_bytes(path: str | None, fmt: str) -> bytes:
    if path:
        return Path(path).read_bytes()
    from PIL import Image
    from skimage import data

    buf = io.BytesIO()
    Image.fromarray(data.astronaut()).save(buf, fmt, **({"quality": 92} if fmt == "JPEG" else {}))
    return buf.getvalue()


def main(argv: list[str] | None = None) -> int:
    from service.preprocess import PreprocessSettings, preprocess
    from service.preprocess.model_sessions import SessionCache

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=30)
    ap.add_argument("--photo", default=None, help="JPEG/PNG/WebP file (default: astronaut)")
    ap.add_argument(
        "--format",
        default="JPEG",
        choices=["JPEG", "PNG", "WEBP"],
        help="how the astronaut is uploaded (default JPEG, quality 92)",
    )
    ap.add_argument("--analysis-size", type=int, default=512)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args(argv)

    cv2.setNumThreads(args.threads)
    settings = PreprocessSettings(threads=args.threads, analysis_size=args.analysis_size)
    cache = SessionCache(args.threads)
    data = portrait_bytes(args.photo, args.format)
    for _ in range(3):  # warm-up: sessions, filter spectra, caches
        preprocess(data, settings=settings, cache=cache)

    stages: dict[str, list[float]] = {}
    cpu: list[float] = []
    for _ in range(args.runs):
        c0 = time.process_time()
        result = preprocess(data, settings=settings, cache=cache)
        cpu.append((time.process_time() - c0) * 1e3)
        for name, ms in result.timings_ms.items():
            stages.setdefault(name, []).append(ms)

    label = args.photo or f"astronaut {args.format}"
    print(
        f"{label} {result.photo_size[0]}×{result.photo_size[1]}, analysis "
        f"{args.analysis_size}², {args.threads} threads, {args.runs} runs "
        f"(median / p90 ms)"
    )
    for name, values in stages.items():
        if name == "total":
            continue
        p90 = float(np.percentile(values, 90))
        print(f"  {name:12s} {statistics.median(values):7.2f} / {p90:7.2f}")
    print(f"  {'cpu time':12s} {statistics.median(cpu):7.2f} (both threads together)")
    print(f"total: {statistics.median(stages['total']):.1f} ms")
    return 0


if __name__ == "__main__":
    sys.exit(main())
