"""Shared by the benchmark scripts: a service process on 127.0.0.1, inputs, statistics."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import httpx
import numpy as np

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


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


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
    """`python -m service` on 127.0.0.1:PORT with extra HAIRNET_* settings; yields a Server."""
    port = free_port()
    full = {**os.environ, "HAIRNET_HOST": "127.0.0.1", "HAIRNET_PORT": str(port), **env}
    out = open(log or os.devnull, "wb")  # noqa: SIM115
    proc = subprocess.Popen(
        [sys.executable, "-m", "service"], cwd=ROOT, env=full, stdout=out, stderr=subprocess.STDOUT
    )
    url = f"http://127.0.0.1:{port}"
    try:
        t_end = time.monotonic() + 120
        while True:
            if proc.poll() is not None:
                raise RuntimeError(f"service exited with {proc.returncode}")
            try:
                if httpx.get(url + "/readyz", timeout=1).status_code == 200:
                    break
            except httpx.HTTPError:
                pass
            if time.monotonic() > t_end:
                raise TimeoutError("service not ready after 120 s")
            time.sleep(0.1)
        yield Server(url, proc.pid)
    finally:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(30)
        except subprocess.TimeoutExpired:
            proc.kill()
        out.close()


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
