"""Peak memory of decoding the worst images the decode budget allows (issue 14).

    python -m bench.decode_memory [--threads 4]

Each case runs in a fresh process: the upload's bytes are read, the baseline RSS taken,
then `intake.decode_image` runs (with the service's `max_work_pixels`, as a photo is
decoded, and in full, as a hair mask is), once and `--threads` times at once (the decode
cap, `HAIRNET_MAX_DECODES`, lets 2 run). Printed: the peak RSS growth (VmHWM − baseline)
and the wall time. The images are real PNGs / a JPEG at the limits of the default
settings: 40 MP and 160 MB of decoded samples (width × height × channels × bytes).
"""

from __future__ import annotations

import argparse
import os
import struct
import subprocess
import sys
import tempfile
import zlib
from pathlib import Path

CASES = {
    # name: (width, height, bit depth, PNG colour type, bytes per pixel)
    "png-rgba8-40MP (alpha 50%)": (6324, 6324, 8, 6, 4),
    "png-rgba16-20MP (alpha 50%)": (4472, 4472, 16, 6, 8),
    "png-grey16-40MP": (6324, 6324, 16, 0, 2),
    "png-rgb8-40MP": (6324, 6324, 8, 2, 3),
}


def _chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


def png(w: int, h: int, depth: int, colour: int, bpp: int) -> bytes:
    pixel = bytes(bpp)
    if colour == 6:  # half-transparent grey: the compositing path runs
        pixel = (b"\x80" * (bpp // 4 * 3)) + (b"\x80" * (bpp // 4))
    row = b"\x00" + pixel * w
    comp = zlib.compressobj(6)
    idat = b"".join(comp.compress(row) for _ in range(h)) + comp.flush()
    ihdr = struct.pack(">IIBBBBB", w, h, depth, colour, 0, 0, 0)
    return (
        b"\x89PNG\r\n\x1a\n" + _chunk(b"IHDR", ihdr) + _chunk(b"IDAT", idat) + _chunk(b"IEND", b"")
    )


def jpeg(w: int, h: int) -> bytes:
    import cv2
    import numpy as np

    img = np.zeros((h, w, 3), np.uint8)
    img[::7] = 200
    return cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 90])[1].tobytes()


CHILD = r"""
import sys, time, threading, resource
from pathlib import Path
from service.preprocess import intake
path, threads, work = sys.argv[1], int(sys.argv[2]), sys.argv[3]
data = Path(path).read_bytes()
intake.decode_image(intake_small := open(sys.argv[4], "rb").read())  # import Pillow, numpy
def rss():
    with open("/proc/self/status") as f:
        return {l.split(":")[0]: int(l.split()[1]) for l in f if l.startswith(("VmRSS", "VmHWM"))}
base = rss()["VmRSS"]
# reset the high-water mark so the peak is this decode's (Linux: write 5 to clear_refs)
with open("/proc/self/clear_refs", "w") as f:
    f.write("5")
limits = intake.IntakeLimits()
mwp = 4_000_000 if work == "photo" else None
t0 = time.perf_counter()
job = (data, limits, mwp)
ts = [threading.Thread(target=intake.decode_image, args=job) for _ in range(threads)]
[t.start() for t in ts]; [t.join() for t in ts]
dt = time.perf_counter() - t0
print((rss()["VmHWM"] - base) / 1024, dt)
"""


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--threads", type=int, default=4)
    a = p.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="hairnet-decode-"))
    small = tmp / "small.png"
    small.write_bytes(png(64, 64, 8, 6, 4))
    files = {name: png(*spec) for name, spec in CASES.items()}
    files["jpeg-rgb-40MP"] = jpeg(6324, 6324)
    root = Path(__file__).resolve().parent.parent
    print(
        f"{'image':30} {'bytes':>9} {'decode as':>9} {'threads':>7} {'peak RSS +MB':>12} {'s':>6}"
    )
    for name, data in files.items():
        f = tmp / "img"
        f.write_bytes(data)
        for work in ("photo", "full"):
            for n in (1, a.threads):
                out = subprocess.run(
                    [sys.executable, "-c", CHILD, str(f), str(n), work, str(small)],
                    cwd=root, capture_output=True, text=True, env={**os.environ},
                )  # fmt: skip
                if out.returncode:
                    print(name, work, n, "failed:", out.stderr.strip().splitlines()[-1])
                    continue
                mb, dt = map(float, out.stdout.split())
                print(f"{name:30} {len(data):>9} {work:>9} {n:>7} {mb:>12.0f} {dt:>6.2f}")


if __name__ == "__main__":
    main()
