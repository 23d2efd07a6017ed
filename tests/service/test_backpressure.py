"""Through the app: queue full → 503 + Retry-After, deadline → 504, a failing batch → 500
for that batch only, draining → 503, batching of concurrent requests."""

from __future__ import annotations

import threading
import time
from concurrent.futures import ThreadPoolExecutor

from service.schemas import Readiness
from tests.service.svc_helpers import assert_error, upload, validated


def slow(runtime, seconds: float, fail_when=None, slept: threading.Event | None = None):
    """Wrap the batcher's model call: sleep first (then set `slept`), raise when
    `fail_when(payloads)`. Returns the batch sizes, in the order the batches ran."""
    inner = runtime.batcher.run_batch
    sizes = []

    def run_batch(payloads):
        sizes.append(len(payloads))
        time.sleep(seconds)
        if slept is not None:
            slept.set()
        if fail_when is not None and fail_when(payloads):
            raise RuntimeError("injected session failure")
        return inner(payloads)

    runtime.batcher.run_batch = run_batch
    return sizes


def post_many(client, png, n: int, **fields) -> list:
    with ThreadPoolExecutor(n) as pool:
        futures = [
            pool.submit(client.post, "/reconstruct", **upload(png, **fields)) for _ in range(n)
        ]
        return [f.result() for f in futures]


def test_full_budget_gives_503_with_retry_after(make_client, orientation_png):
    """Admission at arrival: workers + queue_size = 3 requests in progress, the rest get an
    immediate 503 (before any preprocessing), Retry-After from the setting while no
    service rate has been measured."""
    with make_client(queue_size=2, max_batch=1, workers=1, retry_after_s=3) as c:
        slow(c.app.state.runtime, 0.4)
        answers = post_many(c, orientation_png, 8, strands=10, format="data")
        codes = sorted(r.status_code for r in answers)
        assert set(codes) == {200, 503}, codes
        assert codes.count(200) >= 3  # one running + two queued at least
        refused = [r for r in answers if r.status_code == 503]
        for r in refused:
            assert_error(
                r,
                503,
                "overloaded",
                "the server is at capacity (3 requests in progress); retry after 3 s",
            )
            assert r.headers["retry-after"] == "3"
            assert r.headers["connection"] == "close"  # its body is not read
        metrics = c.get("/metrics").text
        assert 'hairnet_admission_total{result="refused",stage="arrival"}' in metrics
        assert 'hairnet_admission_total{result="admitted",stage="model"}' in metrics
        assert c.get("/readyz").status_code == 200


def test_deadline_gives_504(make_client, orientation_png):
    with make_client(request_timeout_s=0.3) as c:
        slept = threading.Event()
        slow(c.app.state.runtime, 0.8, slept=slept)
        r = c.post("/reconstruct", **upload(orientation_png, strands=10))
        assert not slept.is_set()  # answered at the deadline, not after the model call
        assert_error(
            r, 504, "deadline_exceeded", "the request did not finish within its 0.3 s deadline"
        )


def test_failing_batch_fails_its_callers_only(make_client, orientation_png):
    with make_client(max_batch=4, max_wait_ms=50) as c:
        runtime = c.app.state.runtime
        state = {"fail": True}

        def fail_once(payloads):
            if state["fail"]:
                state["fail"] = False
                return True
            return False

        sizes = slow(runtime, 0.0, fail_once)
        answers = post_many(c, orientation_png, 3, strands=10, format="data")
        failed = [r for r in answers if r.status_code == 500]
        # the first batch fails, every caller in it; the callers in the later ones get 200
        assert len(failed) == sizes[0], ([r.status_code for r in answers], sizes)
        assert sorted(r.status_code for r in answers) == [200] * (3 - sizes[0]) + [500] * sizes[0]
        for r in failed:
            assert_error(
                r,
                500,
                "inference_failed",
                "the model failed on the batch that held this request; retry",
            )
        ok = c.post("/reconstruct", **upload(orientation_png, strands=10, format="data"))
        assert ok.status_code == 200
        assert c.get("/readyz").status_code == 200


def test_concurrent_requests_share_a_batch(make_client, orientation_png):
    with make_client(max_batch=8, max_wait_ms=100) as c:
        sizes = slow(c.app.state.runtime, 0.05)
        answers = post_many(c, orientation_png, 6, strands=20, format="data")
        assert all(r.status_code == 200 for r in answers)
        assert max(sizes) >= 2, sizes
        assert max(int(r.headers["x-batch-size"]) for r in answers) >= 2


def test_draining_refuses_new_work(make_client, orientation_png):
    with make_client(retry_after_s=2) as c:
        runtime = c.app.state.runtime
        runtime.draining = True
        try:
            r = c.post("/reconstruct", **upload(orientation_png))
            assert_error(r, 503, "shutting_down", "the server is shutting down")
            assert r.headers["retry-after"] == "2"
            assert validated(c.get("/readyz"), Readiness, 503)["status"] == "draining"
            assert c.get("/healthz").status_code == 200
        finally:
            runtime.draining = False


def test_not_ready_gives_503(make_client):
    with make_client() as c:
        runtime = c.app.state.runtime
        runtime.ready = False
        try:
            assert_error(
                c.get("/v1/model"), 503, "not_ready", "the model is still loading; retry shortly"
            )
            assert validated(c.get("/readyz"), Readiness, 503)["status"] == "loading"
        finally:
            runtime.ready = True
