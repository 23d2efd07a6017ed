"""Through the app: queue full → 503 + Retry-After, deadline → 504, a failing batch → 500
for that batch only, draining → 503, batching of concurrent requests, and what the app
loaded kept out of full collections."""

from __future__ import annotations

import gc
from concurrent.futures import ThreadPoolExecutor

from service.schemas import Readiness
from tests.harness import metric, wait_until
from tests.model_gate import ModelGate
from tests.service.svc_helpers import assert_error, upload, validated


def submit_many(pool, client, png, n: int, **fields) -> list:
    """n concurrent uploads to /reconstruct on `pool`: their futures."""
    return [pool.submit(client.post, "/reconstruct", **upload(png, **fields)) for _ in range(n)]


def post_many(client, png, n: int, **fields) -> list:
    with ThreadPoolExecutor(n) as pool:
        return [f.result() for f in submit_many(pool, client, png, n, **fields)]


def test_full_budget_gives_503_with_retry_after(make_client, orientation_png):
    """Admission at arrival: workers + queue_size = 3 requests in progress, the rest get an
    immediate 503 (before any preprocessing), Retry-After from the setting while no
    service rate has been measured."""
    with make_client(queue_size=2, max_batch=1, workers=1, retry_after_s=3) as c:
        runtime = c.app.state.runtime
        model = ModelGate.around(runtime, hold=True)  # the first request stays in the model
        with ThreadPoolExecutor(8) as pool:
            try:
                futures = submit_many(pool, c, orientation_png, 8, strands=10, format="data")
                # the three admitted stay in progress while the model is held; the other
                # five are answered meanwhile
                wait_until(
                    lambda: sum(f.done() for f in futures) == 5 and model.entered.is_set(),
                    60,
                    "five requests refused, one in the model",
                )
                assert runtime.admission.active == 3
            finally:
                model.release.set()
            answers = [f.result(60) for f in futures]
        codes = sorted(r.status_code for r in answers)
        assert codes == [200] * 3 + [503] * 5, codes  # one running + two queued, exactly
        assert model.sizes == [1, 1, 1]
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
    """A model call that outlasts the deadline: the answer is the 504, given while the
    model is still held (answered at the deadline, not after the model call)."""
    with make_client(request_timeout_s=0.3) as c:
        model = ModelGate.around(c.app.state.runtime, hold=True)
        try:
            r = c.post("/reconstruct", **upload(orientation_png, strands=10))
            assert not model.ran.is_set()
        finally:
            model.release.set()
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

        model = ModelGate.around(runtime, fail_when=fail_once)
        answers = post_many(c, orientation_png, 3, strands=10, format="data")
        sizes = model.sizes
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
    """Six concurrent requests run in at most two batches: those that arrive within the
    first batch's wait share it; that batch is held in the model until every other request
    is queued behind it, and these then run together in one batch. One worker: a second
    one would take the next request at once and wait for company for a time, not an event."""
    with make_client(max_batch=8, max_wait_ms=100, workers=1) as c:
        batcher = c.app.state.runtime.batcher
        before = c.get("/metrics").text  # the load-time warm-up batches are counted too
        count0, sum0 = (metric(before, f"hairnet_batch_size_{k}") for k in ("count", "sum"))
        model = ModelGate.around(c.app.state.runtime, hold=True)
        with ThreadPoolExecutor(6) as pool:
            try:
                futures = submit_many(pool, c, orientation_png, 6, strands=20, format="data")
                wait_until(
                    lambda: model.entered.is_set() and sum(model.sizes) + batcher.depth == 6,
                    60,
                    "one batch in the model, the other requests queued behind it",
                )
                first = model.sizes[0]
            finally:
                model.release.set()
            answers = [f.result(60) for f in futures]
        assert all(r.status_code == 200 for r in answers)
        sizes = model.sizes
        assert sizes == ([first, 6 - first] if first < 6 else [6]), sizes
        assert max(sizes) >= 2, sizes
        batch_sizes = sorted(int(r.headers["x-batch-size"]) for r in answers)
        assert batch_sizes == sorted([first] * first + [6 - first] * (6 - first)), batch_sizes
        metrics = c.get("/metrics").text
        assert metric(metrics, "hairnet_batch_size_count") - count0 == len(sizes)
        assert metric(metrics, "hairnet_batch_size_sum") - sum0 == 6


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


def test_what_the_app_loaded_is_kept_out_of_full_collections(make_client):
    # a full collection walking the loaded modules and sessions stalled the event loop
    # in bursts (docs/BENCHMARKS.md); frozen while the app runs, given back when it stops
    gc.unfreeze()
    with make_client():
        assert gc.get_freeze_count() > 10_000
    assert gc.get_freeze_count() == 0
