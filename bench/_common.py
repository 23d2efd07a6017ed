"""Shared by the benchmark scripts: a service process on 127.0.0.1, inputs, statistics."""

from __future__ import annotations

import os
import sys
import tempfile
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from tests import harness

ROOT = Path(__file__).resolve().parent.parent
SHIPPED = ROOT / "models" / "hairnet-v1"


def model_dir(arg: str | None) -> Path:
    """--model, else models/hairnet-v1, else a paper-sized random model in /tmp."""
    if arg:
        return Path(arg)
    if (SHIPPED / "model.json").is_file():
        return SHIPPED
    out = Path(tempfile.gettempdir()) / "hairnet-paper-random"
    if not (out / "model.json").is_file():
        from bench.paper_model import build

        print(
            f"no models/hairnet-v1: building a random paper-sized model in {out}", file=sys.stderr
        )
        build(out)
    return out


def orientation_png(seed: int = 0) -> bytes:
    """A SPEC §5 orientation image (hair cap over a body) as the official tools store it."""
    import cv2

    from hairnet import orientation

    label = np.zeros((256, 256), np.float32)
    label[120:256, 70:186] = orientation.LABEL_BODY
    label[40:150, 50:206] = orientation.LABEL_HAIR
    yy, xx = np.mgrid[0:256, 0:256] / 256.0
    phi = 1.0 + 1.5 * np.sin(3 * xx + seed) * yy
    return cv2.imencode(".png", orientation.to_bgr8(orientation.encode(phi, label)))[1].tobytes()


def photo_jpeg() -> bytes:
    """skimage's astronaut portrait (512×512) as a JPEG."""
    import cv2
    import skimage.data

    return cv2.imencode(".jpg", skimage.data.astronaut()[..., ::-1])[1].tobytes()


@dataclass(frozen=True)
class Server:
    """A running `python -m service`: its base URL and process id."""

    url: str
    pid: int

    def cpu_seconds(self) -> tuple[float, float]:
        """(event-loop thread, all other threads) CPU seconds so far, from /proc (Linux).

        The process total counts threads that have ended too; the rest is total − main.
        """

        def seconds(stat: str) -> float:
            with open(stat) as f:
                fields = f.read().rsplit(")", 1)[1].split()
            return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")  # u + s

        total = seconds(f"/proc/{self.pid}/stat")
        main = seconds(f"/proc/{self.pid}/task/{self.pid}/stat")
        return main, total - main

    def peak_rss_mb(self) -> float:
        """Peak resident memory of the process so far (VmHWM), MB."""
        with open(f"/proc/{self.pid}/status") as f:
            line = next(x for x in f if x.startswith("VmHWM"))
        return int(line.split()[1]) / 1024


@contextmanager
def service(env: dict[str, str], log: Path | None = None):
    """`python -m service` on 127.0.0.1:PORT with extra HAIRNET_* settings (the harness of
    the tests, tests/harness.py); yields a Server."""
    with harness.Server(env).start(log) as proc:
        proc.wait_ready(120)
        yield Server(proc.url, proc.pid)


def server_timing(header: str) -> dict[str, float]:
    """'a;dur=1.5, b;dur=2' → {'a': 1.5, 'b': 2.0} (milliseconds)."""
    out = {}
    for part in header.split(","):
        name, _, dur = part.strip().partition(";dur=")
        if dur:
            out[name] = float(dur)
    return out


def pct(values, q: float) -> float:
    return float(np.percentile(np.asarray(values, np.float64), q))
