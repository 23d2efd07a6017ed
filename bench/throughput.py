"""Requests per second of POST /reconstruct with 1, 4 and 16 concurrent clients, batching
on and off, beside the offline ceiling measured in-process.

    python -m bench.throughput [--model DIR] [--precision fp32|int8] [--strands 1024]
                               [--seconds 10] [--clients 1,4,16]

Ceilings (no HTTP, same threads): `model` = the batched network alone (encoder, decoder,
upsampling, strand decoder) at the service's max batch; `pipeline` = that plus the
per-request reconstruction (§3.4) and file export, which the service runs for every
request. The ratio service / pipeline ceiling shows how close the service comes to the
hardware (target ≥ 80% at 16 clients, issue 6).
"""

from __future__ import annotations

import argparse
import http.client
import os
import threading
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from bench._common import model_dir, orientation_png, service


def ceilings(
    folder, precision: str, strands: int, batch: int, seconds: float, threads: int, fmt: str
) -> tuple[float, float]:
    """(model-only, full pipeline) requests per second, in-process."""
    from hairnet.formats import FORMATS
    from service.inference.model import HairNetModel
    from service.inference.work import StrandJob, run_batch
    from service.preprocess import orientation_upload
    from service.reconstruct.density import GridCache
    from service.reconstruct.refine import RefineParams, reconstruct

    model = HairNetModel.load(folder, precision, threads, 1)
    grid = GridCache(model.bust, model.scalp)(strands)
    image = orientation_upload(orientation_png())
    jobs = [StrandJob(image=image, grid=grid)] * batch
    run_batch(model, jobs)  # warm

    def rate(fn) -> float:
        n, t0 = 0, time.perf_counter()
        while time.perf_counter() - t0 < seconds:
            n += fn()
        return n / (time.perf_counter() - t0)

    model_rps = rate(lambda: len(run_batch(model, jobs)))
    params = RefineParams()

    def full() -> int:
        outs = run_batch(model, jobs)
        for out in outs:
            s = reconstruct(
                out.positions, out.curvature_map, grid.roots, model.bust, params,
                phase_seed=grid.cells, threads=threads, cells=out.cells,
            )  # fmt: skip
            FORMATS[fmt].dumps(s)
        return len(outs)

    return model_rps, rate(full)


def multipart(fields: dict[str, str], name: str, filename: str, data: bytes) -> tuple[bytes, str]:
    """(body, content type) of a multipart/form-data request with one file."""
    boundary = "hairnet-bench-boundary"
    parts = [
        f'--{boundary}\r\nContent-Disposition: form-data; name="{k}"\r\n\r\n{v}\r\n'.encode()
        for k, v in fields.items()
    ]
    parts.append(
        f'--{boundary}\r\nContent-Disposition: form-data; name="{name}"; '
        f'filename="{filename}"\r\nContent-Type: image/png\r\n\r\n'.encode()
        + data
        + f"\r\n--{boundary}--\r\n".encode()
    )
    return b"".join(parts), f"multipart/form-data; boundary={boundary}"


def load(url: str, clients: int, seconds: float, strands: int, fmt: str) -> tuple[float, int]:
    """(requests per second, errors) of `clients` closed-loop clients for `seconds`.

    The clients share the machine's cores with the service, so each sends one request
    encoded in advance over a keep-alive http.client connection and reads the answer
    without parsing it: measured 1.35 ms of client CPU a request at 1K strands, where an
    httpx client took 5.3 ms.
    """
    host, port = url.removeprefix("http://").split(":")
    fields = {"input": "orientation", "strands": str(strands), "format": fmt}
    body, content_type = multipart(fields, "image", "o.png", orientation_png())
    done, errors = [0], [0]
    lock = threading.Lock()
    t_end = time.monotonic() + seconds

    def loop() -> None:
        conn = http.client.HTTPConnection(host, int(port), timeout=120)
        try:
            while time.monotonic() < t_end:
                conn.request("POST", "/reconstruct", body, {"Content-Type": content_type})
                r = conn.getresponse()
                r.read()
                with lock:
                    done[0] += r.status == 200
                    errors[0] += r.status != 200
        finally:
            conn.close()

    t0 = time.monotonic()
    with ThreadPoolExecutor(clients) as pool:
        for f in [pool.submit(loop) for _ in range(clients)]:
            f.result()
    return done[0] / (time.monotonic() - t0), errors[0]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--model", default=None)
    p.add_argument("--precision", default="fp32", choices=["fp32", "int8"])
    p.add_argument("--strands", type=int, default=1024)
    p.add_argument("--format", default="data")
    p.add_argument("--seconds", type=float, default=10.0)
    p.add_argument("--clients", default="1,4,16")
    p.add_argument("--max-batch", type=int, default=8)
    p.add_argument("--threads", type=int, default=os.cpu_count() or 2)
    a = p.parse_args()
    folder = model_dir(a.model)
    model_rps, pipe_rps = ceilings(
        folder, a.precision, a.strands, a.max_batch, a.seconds, a.threads, a.format
    )
    print(
        f"model {folder} ({a.precision}), {a.strands} strands, format {a.format}, "
        f"{a.threads} threads"
    )
    print(
        f"offline ceiling, batch {a.max_batch}: model {model_rps:.1f} req/s, "
        f"pipeline (+ reconstruct + export) {pipe_rps:.1f} req/s"
    )
    print(
        f"{'batching':>9} {'clients':>8} {'req/s':>8} {'errors':>7} {'vs model':>9} "
        f"{'vs pipeline':>12}"
    )
    modes = {
        "on": {"HAIRNET_MAX_BATCH": str(a.max_batch), "HAIRNET_MAX_WAIT_MS": "5"},
        "off": {"HAIRNET_MAX_BATCH": "1", "HAIRNET_MAX_WAIT_MS": "0"},
    }
    for mode, extra in modes.items():
        env = {
            "HAIRNET_MODEL_DIR": str(folder),
            "HAIRNET_PRECISION": a.precision,
            "HAIRNET_INTRA_OP_THREADS": str(a.threads),
            "HAIRNET_QUEUE_SIZE": "256",
            **extra,
        }
        with service(env) as url:
            load(url, 2, 1.0, a.strands, a.format)  # warm
            for clients in map(int, a.clients.split(",")):
                rps, errors = load(url, clients, a.seconds, a.strands, a.format)
                print(
                    f"{mode:>9} {clients:>8} {rps:>8.1f} {errors:>7} "
                    f"{rps / model_rps:>8.0%} {rps / pipe_rps:>11.0%}"
                )


if __name__ == "__main__":
    np.set_printoptions(precision=3)
    main()
