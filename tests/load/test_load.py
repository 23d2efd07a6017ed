"""Load, overload, fault, drain and bad-input suite against a real uvicorn on 127.0.0.1.

    pytest -m load -s                            # short form (CI); `make test` runs it too
    HAIRNET_LOAD_SECONDS=60 HAIRNET_LOAD_CLIENTS=16 pytest tests/load -s   # longer

Every loop is bounded in count and time; every server is stopped at the end.
"""

from __future__ import annotations

import json
import os
import shutil
import statistics
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import httpx
import psutil
import pytest

from hairnet.model_folder import ENCODER, STRAND_DECODER
from tests import harness
from tests.service.bad_inputs import cases
from tests.service.svc_helpers import orientation_image, png_bytes, upload

pytestmark = pytest.mark.load

SECONDS = float(os.environ.get("HAIRNET_LOAD_SECONDS", "12"))  # short form for CI
CLIENTS = int(os.environ.get("HAIRNET_LOAD_CLIENTS", "8"))
PNG = png_bytes(orientation_image(0))
REPORT = os.environ.get("HAIRNET_LOAD_REPORT")


def load_server(env: dict[str, str]) -> harness.Server:
    """The service with the load suite's fault switches (tests/load/serve.py)."""
    return harness.Server(env, module="tests.load.serve")


def report(name: str, figures: dict) -> None:
    line = f"[{name}] " + ", ".join(f"{k}={v}" for k, v in figures.items())
    print(line)
    if REPORT:
        with open(REPORT, "a") as f:
            f.write(json.dumps({"suite": name, **figures}) + "\n")


def reconstruct(client: httpx.Client, url: str, strands: int = 1024) -> httpx.Response:
    kw = upload(PNG, strands=strands, format="data")
    return client.post(url + "/reconstruct", files=kw["files"], data=kw["data"])


def hammer(url: str, clients: int, seconds: float, max_requests: int) -> list[tuple]:
    """`clients` threads POST /reconstruct until `seconds` pass (or `max_requests` in all).

    returns : (start monotonic, latency s, status, retry-after header) per request
    """
    results: list[tuple] = []
    lock = threading.Lock()
    t_end = time.monotonic() + seconds

    def client_loop() -> None:
        with httpx.Client(timeout=60.0) as c:
            while time.monotonic() < t_end:
                with lock:
                    if len(results) >= max_requests:
                        return
                t0 = time.monotonic()
                try:
                    r = reconstruct(c, url)
                    item = (t0, time.monotonic() - t0, r.status_code, r.headers.get("retry-after"))
                except httpx.HTTPError as e:
                    item = (t0, time.monotonic() - t0, type(e).__name__, None)
                with lock:
                    results.append(item)

    with ThreadPoolExecutor(clients) as pool:
        for f in [pool.submit(client_loop) for _ in range(clients)]:
            f.result()
    return results


def percentile(values: list[float], q: float) -> float:
    values = sorted(values)
    return values[min(len(values) - 1, int(q * len(values)))]


# ---------------------------------------------------------------------------- load
def test_load(base_env, tmp_path):
    env = {**base_env, "HAIRNET_QUEUE_SIZE": "256", "HAIRNET_MAX_BATCH": "8"}
    with load_server(env).start(tmp_path / "server.log") as srv:
        srv.wait_ready()
        proc = psutil.Process(srv.proc.pid)
        hammer(srv.url, CLIENTS, 3.0, 10_000)  # warm-up: threads, allocator arenas, caches
        rss: list[tuple[float, int]] = []
        stop = threading.Event()

        def sample() -> None:
            while not stop.is_set():
                rss.append((time.monotonic(), proc.memory_info().rss))
                stop.wait(0.2)

        sampler = threading.Thread(target=sample, daemon=True)
        sampler.start()
        t0 = time.monotonic()
        results = hammer(srv.url, CLIENTS, SECONDS, 200_000)
        elapsed = time.monotonic() - t0
        stop.set()
        sampler.join()
        metrics = httpx.get(srv.url + "/metrics").text

    statuses = [r[2] for r in results]
    assert statuses and all(s == 200 for s in statuses), {
        s: statuses.count(s) for s in set(statuses)
    }
    lat = [r[1] for r in results]
    third = max(1, len(rss) // 3)
    first = statistics.mean(v for _, v in rss[:third])
    last = statistics.mean(v for _, v in rss[-third:])
    figures = {
        "clients": CLIENTS,
        "seconds": round(elapsed, 1),
        "requests": len(results),
        "rps": round(len(results) / elapsed, 1),
        "p50_ms": round(1000 * percentile(lat, 0.5), 1),
        "p99_ms": round(1000 * percentile(lat, 0.99), 1),
        "peak_rss_mb": round(max(v for _, v in rss) / 2**20, 1),
        "rss_first_third_mb": round(first / 2**20, 1),
        "rss_last_third_mb": round(last / 2**20, 1),
    }
    report("load", figures)
    assert last <= first * 1.10 + 16 * 2**20, figures  # no memory growth
    assert "hairnet_batch_size_bucket" in metrics


# ---------------------------------------------------------------------------- overload
def test_overload(base_env, tmp_path):
    env = {
        **base_env,
        "HAIRNET_QUEUE_SIZE": "4",
        "HAIRNET_MAX_BATCH": "2",
        "HAIRNET_RETRY_AFTER_S": "2",
        "HAIRNET_TEST_SLOW_S": "0.05",
    }
    with load_server(env).start(tmp_path / "server.log") as srv:
        srv.wait_ready()
        results = hammer(srv.url, 48, min(SECONDS, 6.0), 5_000)
        statuses = [r[2] for r in results]
        counts = {s: statuses.count(s) for s in set(statuses)}
        report(
            "overload",
            {
                "clients": 48,
                "requests": len(results),
                **{f"status_{k}": v for k, v in counts.items()},
            },
        )
        assert set(counts) <= {200, 503}, counts
        assert counts.get(200, 0) > 0 and counts.get(503, 0) > 0, counts
        # Retry-After: the setting (2) until a service rate is measured, then from the rate
        assert all(r[3] is not None and int(r[3]) >= 1 for r in results if r[2] == 503)
        assert httpx.get(srv.url + "/readyz").status_code == 200
        with httpx.Client(timeout=30) as c:
            assert reconstruct(c, srv.url).status_code == 200
        metrics = httpx.get(srv.url + "/metrics").text
        # refused at arrival (the admission budget, service/admission.py), before the queue
        assert 'hairnet_admission_total{result="refused",stage="arrival"}' in metrics


# ---------------------------------------------------------------------------- faults
def test_fault_inside_a_batch(base_env, tmp_path):
    """The poisoned batch answers 500; the requests around it, in flight at the same time
    in other batches, all get 200."""
    env = {**base_env, "HAIRNET_TEST_POISON": "1", "HAIRNET_MAX_BATCH": "1"}
    poison = [0.123, -0.456] + [0.0] * 510
    with load_server(env).start(tmp_path / "server.log") as srv:
        srv.wait_ready()

        def good(_) -> int:
            with httpx.Client(timeout=60) as c:
                return reconstruct(c, srv.url, strands=10).status_code

        with httpx.Client(timeout=30) as c, ThreadPoolExecutor(4) as pool:
            others = [pool.submit(good, i) for i in range(4)]
            r = c.post(srv.url + "/interpolate", json={"latents": [poison, poison], "strands": 10})
            assert r.status_code == 500
            assert r.json() == {
                "error": {
                    "code": "inference_failed",
                    "message": "the model failed on the batch that held this request; retry",
                }
            }
            assert [f.result() for f in others] == [200] * 4  # the other batches are fine
            assert reconstruct(c, srv.url).status_code == 200  # and so is the next request
            assert c.get(srv.url + "/readyz").status_code == 200
        assert "injected fault" in srv.log()


def _start_broken(base_env, tmp_path, model_dir, breakage) -> tuple[int, str, bool]:
    """(exit code, log, whether /readyz ever answered 200) of a service on a broken copy."""
    broken = Path(shutil.copytree(model_dir, tmp_path / "broken"))
    breakage(broken)
    srv = load_server({**base_env, "HAIRNET_MODEL_DIR": str(broken)}).start(tmp_path / "log")
    try:
        srv.wait_ready(60)
        ready = True
    except RuntimeError:  # it exited before it was ever ready
        ready = False
    code = srv.stop()
    return code, srv.log(), ready


def test_missing_model_file_exits_naming_it(base_env, tmp_path, model_dir):
    code, log, ready = _start_broken(
        base_env, tmp_path, model_dir, lambda d: (d / STRAND_DECODER.file).unlink()
    )
    assert code != 0 and not ready
    assert f"{tmp_path / 'broken' / STRAND_DECODER.file} is missing" in log


def test_corrupt_model_file_exits_naming_it(base_env, tmp_path, model_dir):
    def corrupt(d: Path) -> None:
        data = bytearray((d / ENCODER.file).read_bytes())
        data[len(data) // 3 : len(data) // 3 + 64] = b"\x00" * 64
        (d / ENCODER.file).write_bytes(bytes(data))

    code, log, ready = _start_broken(base_env, tmp_path, model_dir, corrupt)
    assert code != 0 and not ready
    assert f"{tmp_path / 'broken' / ENCODER.file} is corrupt" in log


# ---------------------------------------------------------------------------- drain
def test_sigterm_drains_accepted_requests(base_env, tmp_path):
    env = {**base_env, "HAIRNET_TEST_SLOW_S": "0.6", "HAIRNET_MAX_BATCH": "1"}
    srv = load_server(env).start(tmp_path / "server.log")
    try:
        srv.wait_ready()
        with ThreadPoolExecutor(3) as pool:

            def one(_):
                with httpx.Client(timeout=30) as c:
                    return reconstruct(c, srv.url, strands=10).status_code

            def readyz() -> int | str:
                try:
                    return httpx.get(srv.url + "/readyz", timeout=2).status_code
                except httpx.HTTPError:
                    return "refused"

            futures = [pool.submit(one, i) for i in range(3)]
            # all three are in (one in the model, two queued): three + the scrape itself
            harness.wait_until(
                lambda: (srv.metric("hairnet_in_flight") or 0) >= 4, 20, "three requests in"
            )
            srv.proc.send_signal(15)
            harness.wait_until(lambda: readyz() in (503, "refused"), 10, "not ready on SIGTERM")
            codes = [f.result() for f in futures]
        assert codes == [200, 200, 200]  # nothing accepted is lost
        assert srv.proc.wait(30) in (0, -15)  # uvicorn re-raises SIGTERM after its drain
    finally:
        srv.stop()


# ---------------------------------------------------------------------------- bad input
def test_bad_input_catalogue_over_http(base_env, tmp_path):
    with load_server(base_env).start(tmp_path / "server.log") as srv:
        srv.wait_ready()
        with httpx.Client(timeout=60) as c:
            for case in cases():
                r = c.post(srv.url + case.path, **case.kwargs)
                assert r.status_code == case.status, (case.name, r.text)
                assert r.json()["error"]["code"] == case.code, (case.name, r.text)
                assert case.fragment in r.json()["error"]["message"], (case.name, r.text)

            def chunked():  # no Content-Length: counted while it streams
                yield (
                    b'--b\r\nContent-Disposition: form-data; name="image"; '
                    b'filename="big.png"\r\nContent-Type: image/png\r\n\r\n'
                )
                for _ in range(25):
                    yield b"\x00" * (1 << 20)

            r = c.post(
                srv.url + "/reconstruct",
                content=chunked(),
                headers={"content-type": "multipart/form-data; boundary=b"},
            )
            assert r.status_code == 413 and r.json()["error"]["code"] == "too_large"
            assert c.get(srv.url + "/readyz").status_code == 200
            assert reconstruct(c, srv.url).status_code == 200
        report("bad_input", {"cases": len(cases()) + 1})


@pytest.mark.parametrize("path", ["/healthz", "/metrics"])
def test_probes_open_with_keys(base_env, tmp_path, path):
    env = {**base_env, "HAIRNET_API_KEYS": "k" * 32}
    with load_server(env).start(tmp_path / "server.log") as srv:
        srv.wait_ready()
        assert httpx.get(srv.url + path).status_code == 200
        with httpx.Client() as c:
            r = reconstruct(c, srv.url)
            assert r.status_code == 401
