"""Requests per second of POST /reconstruct beside the model's in-process ceiling.

1, 4 and 16 concurrent clients, batching on and off, against `python -m service`.

    python -m bench.throughput [--model DIR] [--precision fp32|int8] [--strands 1024]
                               [--seconds 4] [--rounds 3] [--clients 1,4,16]
                               [--threads N] [--workers N] [--photo]
    python -m bench.throughput --burst 50,200,500 [--hostile] [--repeat 3]   # overload (#14)

`--burst`: N portrait requests sent at once (`bench.burst_client`: connections opened
first and given `--settle` seconds to be accepted, then every request started in one
pass), against the service with its default admission settings, once with
`Expect: 100-continue` (the body follows the server's go-ahead) and once without; per N:
the answers by status, their latencies (p50 / p99 / max; "read": as the one client read
the answer, "arrived": as the kernel received it at the client's socket, what N
independent clients would see), how many 503s carried Retry-After, and /healthz latency
polled during the burst (from a process of its own: `bench.healthz_probe`); then the same
bursts against `bench/refusing_server.py`, which answers every head at once on uvloop as
uvicorn serves the service: the client's own floor.
`--hostile`: the bad-input catalogue
(tests/service/bad_inputs.py), slow-header connections and an oversized header, while
/healthz is polled; its p50 / p99 / max.

Ceilings (no HTTP, same thread settings as the service): `model` = the batched network
alone (encoder, decoder, upsampling, strand decoder) at the service's max batch, run by
`--workers` threads at once as the service's model workers run; `pipeline` = that plus the
per-request reconstruction (§3.4) and file export, which the service runs for every
request. The target of issue 6 is service / model ≥ 80% at 16 clients.

This machine's speed drifts by up to 2× within a minute (shared host), so one ceiling
measured at the start says little about a load run a minute later. Every round therefore
measures both ceilings and then each client count, in windows of `--seconds`, and a ratio
is taken within its round; the table gives the median over the rounds, and the spread.
It also gives where the CPU went, per request: the service's event-loop thread (HTTP,
FastAPI), its other threads (model workers, per-request reconstruction and export), and
this process (the load clients), from /proc and `time.process_time`.
"""

from __future__ import annotations

import argparse
import contextlib
import http.client
import json
import os
import statistics
import threading
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from bench._common import model_dir, orientation_png, photo_jpeg, service
from bench.burst_client import send_burst
from hairnet.model_folder import PRECISIONS


def ceilings(
    folder, precision: str, strands: int, batch: int, threads: int, workers: int, fmt: str
) -> tuple[Callable[[float], float], Callable[[float], float]]:
    """(model-only, full pipeline) rate functions: seconds → requests per second, in-process."""
    from threadpoolctl import threadpool_limits

    from hairnet.formats import FORMATS
    from service.inference.model import HairNetModel
    from service.inference.strand_jobs import StrandJob, run_batch
    from service.preprocess import orientation_upload
    from service.reconstruct.density import GridCache
    from service.reconstruct.refine import RefineParams, reconstruct

    threadpool_limits(1, user_api="blas")  # as the service does (HAIRNET_BLAS_THREADS)
    model = HairNetModel.load(folder, precision, threads, 1)
    grid = GridCache(model.bust, model.scalp)(strands)
    image = orientation_upload(orientation_png())
    jobs = [StrandJob(image=image, grid=grid, mirror_average=True)] * batch  # the default
    run_batch(model, jobs)  # warm
    params = RefineParams()

    def network() -> int:
        return len(run_batch(model, jobs))

    def full() -> int:
        outs = run_batch(model, jobs)
        for out in outs:
            s = reconstruct(
                out.positions, out.curvature_map, grid.roots, model.bust, params,
                phase_seed=grid.cells, threads=threads, cells=out.cells,
            )  # fmt: skip
            FORMATS[fmt].dumps(s)
        return len(outs)

    def rate(fn: Callable[[], int]) -> Callable[[float], float]:
        def measure(seconds: float) -> float:
            counts = [0] * workers
            t_end = time.perf_counter() + seconds

            def loop(k: int) -> None:
                while time.perf_counter() < t_end:
                    counts[k] += fn()

            t0 = time.perf_counter()
            with ThreadPoolExecutor(workers) as pool:
                list(pool.map(loop, range(workers)))
            return sum(counts) / (time.perf_counter() - t0)

        return measure

    return rate(network), rate(full)


def multipart(
    fields: dict[str, str], name: str, filename: str, data: bytes, media: str = "image/png"
) -> tuple[bytes, str]:
    """(body, content type) of a multipart/form-data request with one file."""
    boundary = "hairnet-bench-boundary"
    parts = [
        f'--{boundary}\r\nContent-Disposition: form-data; name="{k}"\r\n\r\n{v}\r\n'.encode()
        for k, v in fields.items()
    ]
    parts.append(
        f'--{boundary}\r\nContent-Disposition: form-data; name="{name}"; '
        f'filename="{filename}"\r\nContent-Type: {media}\r\n\r\n'.encode()
        + data
        + f"\r\n--{boundary}--\r\n".encode()
    )
    return b"".join(parts), f"multipart/form-data; boundary={boundary}"


def load(
    url: str, clients: int, seconds: float, strands: int, fmt: str, photo: bool = False
) -> tuple[float, int, int]:
    """(requests per second, errors, answers) of `clients` closed-loop clients for `seconds`.

    The clients share the machine's cores with the service, so each sends one request
    encoded in advance over a keep-alive http.client connection and reads the answer
    without parsing it, for a fraction of the client CPU a request that an httpx client
    took (docs/BENCHMARKS.md, "Figures moved out of the code").
    """
    host, port = url.removeprefix("http://").split(":")
    fields = {"strands": str(strands), "format": fmt}
    if photo:  # the whole path: decoding, face and pose, mask, orientation field
        body, content_type = multipart(fields, "image", "p.jpg", photo_jpeg(), "image/jpeg")
    else:
        fields["input"] = "orientation"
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
    return done[0] / (time.monotonic() - t0), errors[0], done[0] + errors[0]


class Prober:
    """GET /healthz every 10 ms from its own process (`bench.healthz_probe`) while the
    block runs; latencies in seconds."""

    def __init__(self, url: str):
        self.host, self.port = url.removeprefix("http://").split(":")
        self.latencies: list[float] = []
        self.failures = 0

    def __enter__(self) -> Prober:
        import subprocess
        import sys

        self._proc = subprocess.Popen(
            [sys.executable, "-m", "bench.healthz_probe", self.host, self.port],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
        )  # fmt: skip
        self._proc.stdout.readline()  # "ready": it has probed once
        return self

    def __exit__(self, *exc) -> None:
        self._proc.stdin.close()
        result = json.loads(self._proc.stdout.readline())
        self._proc.wait(30)
        self.latencies, self.failures = result["latencies"], result["failures"]

    def summary(self) -> str:
        if not self.latencies:
            return "no /healthz answer"
        ms = [1000 * x for x in self.latencies]
        return (
            f"/healthz {len(ms)} probes: p50 {np.percentile(ms, 50):.1f} ms, "
            f"p99 {np.percentile(ms, 99):.1f} ms, max {max(ms):.1f} ms"
            + (f", {self.failures} failed" if self.failures else "")
        )


def burst(
    url: str, n: int, strands: int, fmt: str, expect: bool, settle_s: float = 0.0
) -> float | None:
    """N portrait requests at once (`bench.burst_client`); prints status counts and both
    latencies: as the client read the answer, and as it arrived at the client's socket.
    Returns the 503s' arrival p50 in ms (None without 503s).

    `expect`: each request sends `Expect: 100-continue` and its body only after the
    `100 Continue` (as curl does for large uploads), so a refused request sends no body;
    without it this one client writes all N bodies (≈ 100 KB each) in one pass, and the
    refusals' read latency is mostly its own writing.
    """
    host, port = url.removeprefix("http://").split(":")
    fields = {"strands": str(strands), "format": fmt}
    body, content_type = multipart(fields, "image", "p.jpg", photo_jpeg(), "image/jpeg")
    head = (
        f"POST /reconstruct HTTP/1.1\r\nHost: {host}\r\nContent-Type: {content_type}\r\n"
        f"Content-Length: {len(body)}\r\nConnection: close\r\n"
        + ("Expect: 100-continue\r\n" if expect else "")
        + "\r\n"
    ).encode()
    with Prober(url) as probe:
        answers, wall = send_burst(host, int(port), head, body, n, expect, settle_s)
    counts: dict = {}
    for a in answers:
        counts[a.status] = counts.get(a.status, 0) + 1
    how = "Expect: 100-continue" if expect else "head and body in one write"
    print(
        f"burst of {n} ({strands} strands, {fmt}; {how}; connections settled {settle_s:g} s), "
        f"all answered in {wall:.1f} s: {counts}"
    )
    refused_p50 = None
    for status in sorted(counts, key=str):
        mine = [a for a in answers if a.status == status]
        read = [1000 * a.latency_s for a in mine]
        came = [1000 * a.arrival_s for a in mine if a.arrival_s is not None]
        extra = ""
        if status == 503:
            refused_p50 = float(np.percentile(came, 50)) if came else None
            retry = sorted({int(a.retry_after) for a in mine if a.retry_after})
            with_retry = sum(1 for a in mine if a.retry_after)
            extra = f", {with_retry} with Retry-After (values {retry[:6]})"
        print(
            f"  {status}: {len(mine)}, read p50 {np.percentile(read, 50):.0f} ms, "
            f"p99 {np.percentile(read, 99):.0f}, max {max(read):.0f}; "
            + (
                f"arrived p50 {np.percentile(came, 50):.0f} ms, "
                f"p99 {np.percentile(came, 99):.0f}, max {max(came):.0f}"
                if came
                else "no arrival stamps"
            )
            + extra
        )
    print(f"  {probe.summary()}")
    return refused_p50


def burst_summary(service_p50: dict, floor_p50: dict) -> None:
    """The 503s' arrival p50 of every repeat, service beside floor, per (N, way of sending)."""

    def listed(xs: list) -> str:
        return ", ".join("–" if x is None else f"{x:.0f}" for x in xs)

    print("503 arrival p50 (ms) of each repeat: the service | the floor")
    for (n, expect), values in service_p50.items():
        how = "Expect" if expect else "one write"
        within = sum(1 for x in values if x is not None and x <= 50)
        print(
            f"  {n:>4} {how:>9}: {listed(values)} | {listed(floor_p50.get((n, expect), []))}"
            f"   (≤ 50 ms in {within} of {len(values)})"
        )


@contextlib.contextmanager
def refusing_server(loop: str = "uvloop"):
    """`python -m bench.refusing_server` on a free port, serving on `loop`; yields its URL."""
    import subprocess
    import sys

    from tests.harness import free_port, wait_until

    port = free_port()
    proc = subprocess.Popen([sys.executable, "-m", "bench.refusing_server", str(port), loop])
    url = f"http://127.0.0.1:{port}"
    try:
        wait_until(lambda: _answers(url), 30, "bench.refusing_server")
        yield url
    finally:
        proc.kill()
        proc.wait()


def _answers(url: str) -> bool:
    host, port = url.removeprefix("http://").split(":")
    try:
        conn = http.client.HTTPConnection(host, int(port), timeout=1)
        conn.request("GET", "/healthz")
        return conn.getresponse().status == 200
    except OSError:
        return False


def hostile(url: str) -> None:
    """The bad-input catalogue, slow heads and an oversized header while /healthz is
    polled."""
    import socket

    import httpx

    from tests.service.bad_inputs import cases

    host, port = url.removeprefix("http://").split(":")
    catalogue = cases()
    slow = []
    with Prober(url) as probe:
        for _ in range(50):  # slow-header connections
            s = socket.create_connection((host, int(port)))
            s.sendall(b"GET /healthz HTTP/1.1\r\nHost: x\r\n")
            slow.append(s)
        try:  # an 80 MB header: cut at the head limit
            with socket.create_connection((host, int(port)), timeout=30) as s:
                s.sendall(b"GET /healthz HTTP/1.1\r\nX-Big: " + b"a" * 80_000_000)
        except OSError:
            pass
        with httpx.Client(timeout=120) as c, ThreadPoolExecutor(4) as pool:
            statuses = list(
                pool.map(lambda case: c.post(url + case.path, **case.kwargs).status_code, catalogue)
            )
        bad = [c.name for c, st in zip(catalogue, statuses, strict=True) if st != c.status]
        for s in slow:
            s.close()
    print(
        f"hostile suite: {len(catalogue)} cases ({len(bad)} unexpected: {bad}), 50 slow heads, "
        "an 80 MB header"
    )
    print(f"  {probe.summary()}")


def main() -> None:
    p = argparse.ArgumentParser(
        description=__doc__.split("\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="\n".join(__doc__.split("\n")[1:]),
    )  # fmt: skip
    p.add_argument("--model", default=None, help="model folder (default: the shipped one)")
    p.add_argument("--precision", default="fp32", choices=PRECISIONS)
    p.add_argument("--strands", type=int, default=1024, help="strands a request asks for")
    p.add_argument("--format", default="data", help="answer format of the requests")
    p.add_argument("--seconds", type=float, default=4.0, help="length of one window, s")
    p.add_argument("--rounds", type=int, default=3, help="rounds of (ceilings, clients)")
    p.add_argument("--clients", default="1,4,16", help="comma-separated client counts")
    p.add_argument("--max-batch", type=int, default=8)
    p.add_argument("--threads", type=int, default=1, help="onnxruntime threads a run")
    p.add_argument("--workers", type=int, default=os.cpu_count() or 2, help="model workers")
    p.add_argument(
        "--photo", action="store_true", help="send a portrait JPEG (default: an orientation PNG)"
    )
    p.add_argument("--burst", default=None, help="comma-separated N: N photo requests at once")
    p.add_argument("--hostile", action="store_true", help="with --burst: the hostile suite too")
    p.add_argument(
        "--repeat", type=int, default=1,
        help="with --burst: each burst this many times (in turn), the p50s summed up at the end",
    )  # fmt: skip
    p.add_argument(
        "--settle", type=float, default=0.0,
        help="with --burst: seconds the opened connections are given to be accepted before "
        "the requests are written (0: written at once, the accepting counted in)",
    )  # fmt: skip
    a = p.parse_args()
    folder = model_dir(a.model)
    if a.burst:
        sizes = list(map(int, a.burst.split(",")))
        env = {"HAIRNET_MODEL_DIR": str(folder), "HAIRNET_PRECISION": a.precision}
        ways = [(n, expect) for _ in range(a.repeat) for n in sizes for expect in (True, False)]
        service_p50: dict = {}
        floor_p50: dict = {}
        with service(env) as server:
            print(f"model {folder} ({a.precision}), default admission settings")
            burst(server.url, 4, a.strands, a.format, expect=True)  # warm
            for n, expect in ways:
                p50 = burst(server.url, n, a.strands, a.format, expect, a.settle)
                service_p50.setdefault((n, expect), []).append(p50)
                time.sleep(2)
            if a.hostile:
                hostile(server.url)
        print("the client's floor: the same bursts against bench/refusing_server.py")
        with refusing_server() as url:
            for n, expect in ways:
                p50 = burst(url, n, a.strands, a.format, expect, a.settle)
                floor_p50.setdefault((n, expect), []).append(p50)
        burst_summary(service_p50, floor_p50)
        return
    model_rate, pipe_rate = ceilings(
        folder, a.precision, a.strands, a.max_batch, a.threads, a.workers, a.format
    )
    clients = list(map(int, a.clients.split(",")))
    print(
        f"model {folder} ({a.precision}), {a.strands} strands, format {a.format}, "
        f"{a.threads} onnxruntime threads × {a.workers} workers, batch ≤ {a.max_batch}, "
        f"{a.rounds} rounds of {a.seconds:g} s windows, "
        f"{'portrait JPEG' if a.photo else 'orientation PNG'} uploads"
    )
    modes = {
        "on": {"HAIRNET_MAX_BATCH": str(a.max_batch), "HAIRNET_MAX_WAIT_MS": "5"},
        "off": {"HAIRNET_MAX_BATCH": "1", "HAIRNET_MAX_WAIT_MS": "0"},
    }
    rows: dict[tuple[str, int], list[tuple[float, ...]]] = {}
    ceiling_rows: list[tuple[float, float]] = []
    for mode, extra in modes.items():
        env = {
            "HAIRNET_MODEL_DIR": str(folder),
            "HAIRNET_PRECISION": a.precision,
            "HAIRNET_INTRA_OP_THREADS": str(a.threads),
            "HAIRNET_WORKERS": str(a.workers),
            "HAIRNET_QUEUE_SIZE": "256",
            **extra,
        }
        with service(env) as server:
            load(server.url, 2, 1.0, a.strands, a.format, a.photo)  # warm
            for _ in range(a.rounds):
                model_rps, pipe_rps = model_rate(a.seconds), pipe_rate(a.seconds)
                ceiling_rows.append((model_rps, pipe_rps))
                for n in clients:
                    cpu0, own0 = server.cpu_seconds(), time.process_time()
                    rps, errors, answers = load(
                        server.url, n, a.seconds, a.strands, a.format, a.photo
                    )
                    cpu1, own1 = server.cpu_seconds(), time.process_time()
                    if errors:
                        raise SystemExit(f"{errors} requests failed ({mode}, {n} clients)")
                    per = 1000.0 / max(answers, 1)  # seconds → ms per request
                    rows.setdefault((mode, n), []).append(
                        (
                            rps,
                            rps / model_rps,
                            rps / pipe_rps,
                            (cpu1[0] - cpu0[0]) * per,
                            (cpu1[1] - cpu0[1]) * per,
                            (own1 - own0) * per,
                        )
                    )
    med = statistics.median
    print(
        f"offline ceiling (median of {len(ceiling_rows)} windows): "
        f"model {med(r[0] for r in ceiling_rows):.1f} req/s "
        f"({min(r[0] for r in ceiling_rows):.1f}–{max(r[0] for r in ceiling_rows):.1f}), "
        f"pipeline (+ reconstruct + export) {med(r[1] for r in ceiling_rows):.1f} req/s"
    )
    print(
        f"{'batching':>9} {'clients':>8} {'req/s':>8} {'vs model':>16} {'vs pipeline':>12}"
        f"   CPU ms a request: {'loop':>5} {'others':>6} {'clients':>7}"
    )
    for (mode, n), runs in rows.items():
        ratios = [r[1] for r in runs]
        print(
            f"{mode:>9} {n:>8} {med(r[0] for r in runs):>8.1f} "
            f"{med(ratios):>7.0%} ({min(ratios):.0%}–{max(ratios):.0%}) "
            f"{med(r[2] for r in runs):>11.0%}"
            f"   {'':17} {med(r[3] for r in runs):>5.1f} {med(r[4] for r in runs):>6.1f} "
            f"{med(r[5] for r in runs):>7.1f}"
        )


if __name__ == "__main__":
    np.set_printoptions(precision=3)
    main()
