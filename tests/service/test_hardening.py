"""Issue 14 through the app: one admission budget at arrival (held until the CPU is free),
answers serialised off the loop, /healthz answering while the largest request and answer
are handled, bounded image decoding (cost budget, no full-size float copy, a cap on
concurrent decodes)."""

from __future__ import annotations

import io
import statistics
import threading
import time
import tracemalloc
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

from service.flow import prepare
from service.preprocess import colour_modes, image_header, intake
from service.schemas import ReconstructResponse
from tests.harness import wait_until
from tests.service.svc_helpers import assert_error, upload, validated

Z = [0.0] * 512


def test_budget_is_held_until_a_cut_stage_thread_ends(make_client, orientation_png, monkeypatch):
    """A request cut at its deadline while its preprocessing runs answers 504 at once, but
    its slot stays taken until that thread ends: the next request is refused (503 with
    Retry-After) instead of piling more work onto a busy CPU."""
    release = threading.Event()
    entered = threading.Event()
    inner = prepare.prepare_job

    def blocking(*args):
        entered.set()
        release.wait(30)
        return inner(*args)

    monkeypatch.setattr(prepare, "prepare_job", blocking)
    with make_client(max_in_flight=1, request_timeout_s=0.5) as c:
        admission = c.app.state.runtime.admission
        try:
            r = c.post("/reconstruct", **upload(orientation_png, strands=10))
            assert_error(r, 504, "deadline_exceeded")
            assert entered.is_set() and admission.active == 1
            r = c.post("/reconstruct", **upload(orientation_png, strands=10))
            assert_error(r, 503, "overloaded", "the server is at capacity (1 requests")
            assert int(r.headers["retry-after"]) >= 1
        finally:
            release.set()
        wait_until(lambda: admission.active == 0, 30, "the slot freed")
        monkeypatch.setattr(prepare, "prepare_job", inner)
        admission.timeout_s = 60.0  # the next deadline long enough for a busy machine
        r = c.post("/reconstruct", **upload(orientation_png, strands=10, format="data"))
        assert r.status_code == 200  # admitted again once the slot is free
        metrics = c.get("/metrics").text
        assert 'hairnet_admission_total{result="expired",stage="preprocess"} 1.0' in metrics
        assert 'hairnet_admission_total{result="refused",stage="arrival"} 1.0' in metrics


def test_retry_after_follows_the_measured_rate():
    from service.admission import Admission, Overloaded

    a = Admission(capacity=4, timeout_s=30, retry_after_s=7)
    assert a.retry_after() == 7  # nothing measured yet: the setting
    tickets = [a.admit() for _ in range(4)]
    with pytest.raises(Overloaded) as e:
        a.admit()
    assert e.value.retry_after == 7
    for i in range(11):  # 1 completion per busy second
        a.record(float(i))
    assert a.rate() == pytest.approx(1.0)
    with pytest.raises(Overloaded) as e:
        a.admit()
    assert 1 <= e.value.retry_after <= 3  # one excess request at 1/s
    for t in tickets:
        t.drop()
    # a rate too low for the deadline refuses even with room in the budget ...
    a = Admission(capacity=100, timeout_s=2, retry_after_s=1)
    for i in range(4):
        a.record(10.0 * i)  # 0.1/s
    first = a.admit()  # ... but never on an idle server
    with pytest.raises(Overloaded, match="would not finish within the 2 s deadline"):
        a.admit()
    first.drop()


def test_idle_time_does_not_lower_the_rate(monkeypatch):
    """On a test clock: five requests of 20 ms of work, each followed by 100 ms idle."""
    from types import SimpleNamespace

    from service import admission

    clock = SimpleNamespace(now=1000.0)
    monkeypatch.setattr(admission, "time", SimpleNamespace(monotonic=lambda: clock.now))
    a = admission.Admission(capacity=10, timeout_s=30, retry_after_s=1)
    for _ in range(5):
        t = a.admit()
        clock.now += 0.02  # 20 ms of work ...
        t.drop()
        clock.now += 0.1  # ... then 100 ms idle
    # 4 intervals over 80 ms of busy time: 50/s (over the 0.52 s of wall time, 8/s)
    assert a.rate() == pytest.approx(50.0)


def test_json_answers_are_written_in_pieces(make_client, orientation_png):
    with make_client() as c:
        r = c.post("/reconstruct", **upload(orientation_png, strands=3000))
        body = validated(r, ReconstructResponse)
        assert len(body["strands"]) == 3000 and len(body["strands"][0]) == 100
        assert int(r.headers["content-length"]) == len(r.content)


def test_healthz_answers_during_the_largest_request_and_answer(make_client, orientation_png):
    """/healthz keeps answering while a 30K-strand JSON answer, a 16 × 7,500-strand JSON
    answer and the largest JSON body allowed are being handled: every probe answers 200,
    and probes start and finish while each of the two large answers is in progress (the
    loop is not held for the whole of either). The probes' latency is printed, not
    asserted: bench.throughput --burst measures the 50 ms target."""
    big_json = b'{"latents": [' + b",".join([b"[" + b",".join([b"0.0001"] * 512) + b"]"] * 16)
    big_json += b'], "strands": 10, "format": "data"}'
    with make_client() as c:
        stop = threading.Event()
        events: list[tuple] = []  # in the order they happened (list.append is atomic)
        latencies: list[float] = []
        failures: list[BaseException] = []

        def poll() -> None:
            try:
                while not stop.is_set():
                    events.append(("probe",))
                    t0 = time.perf_counter()
                    status = c.get("/healthz").status_code
                    latencies.append(time.perf_counter() - t0)
                    events.append(("answered", status))
                    time.sleep(0.01)  # pacing, not ordering: ~100 probes a second
            except BaseException as e:  # fails the test below, not just this thread
                failures.append(e)

        def call(name: str, *args, **kwargs) -> int:
            events.append(("start", name))
            try:
                return c.post(*args, **kwargs).status_code
            finally:
                events.append(("end", name))

        poller = threading.Thread(target=poll)
        poller.start()
        try:
            wait_until(lambda: ("answered", 200) in events, 30, "a first /healthz answer")
            codes = [
                call("30K strands", "/reconstruct", **upload(orientation_png, strands=30000)),
                call(
                    "16 × 7,500 strands",
                    "/interpolate",
                    json={"latents": [Z, Z], "steps": 16, "strands": 7500, "refine": False},
                ),
                call(
                    "largest body",
                    "/interpolate",
                    content=big_json,
                    headers={"content-type": "application/json"},
                ),
            ]
        finally:
            stop.set()
            poller.join(60)
        assert not poller.is_alive(), "a /healthz probe never came back"
        assert not failures, failures
        assert codes == [200, 200, 200], codes
        answers = [e[1] for e in events if e[0] == "answered"]
        assert len(answers) >= 5 and set(answers) == {200}, answers
        for name in ("30K strands", "16 × 7,500 strands"):
            during = events[events.index(("start", name)) : events.index(("end", name))]
            # a probe sent after the request began and answered before it ended
            kinds = [e[0] for e in during]
            assert "probe" in kinds and "answered" in kinds[kinds.index("probe") :], (
                f"no /healthz answered while the {name} request was in progress"
            )
        p99 = float(np.percentile(latencies, 99))
        print(
            f"/healthz during heavy work: {len(latencies)} probes, "
            f"median {1000 * statistics.median(latencies):.1f} ms, p99 {1000 * p99:.1f} ms"
        )


# ---------------------------------------------------------------- decoding
def _old_over_white(rgba: np.ndarray) -> np.ndarray:
    a = rgba[..., 3:4].astype(np.float32) / 255.0
    return np.round(rgba[..., :3].astype(np.float32) * a + 255.0 * (1.0 - a)).astype(np.uint8)


def test_alpha_and_16_bit_conversions_match_the_float_formulas():
    rng = np.random.default_rng(0)
    rgba = rng.integers(0, 256, (300, 517, 4), dtype=np.uint8)
    rgb, alpha = colour_modes.over_white(rgba)
    diff = np.abs(rgb.astype(int) - _old_over_white(rgba).astype(int))
    assert diff.max() <= 1 and (diff == 0).mean() > 0.99  # float32 rounding at .5
    assert np.array_equal(alpha, rgba[..., 3])
    grey = rng.integers(0, 65536, (301, 203), dtype=np.uint16)
    want = np.clip(np.round(grey.astype(np.float64) * (255.0 / 65535.0)), 0, 255)
    assert np.array_equal(colour_modes.grey16_to_rgb(grey, 65535)[..., 0], want.astype(np.uint8))


def test_alpha_composite_makes_no_full_size_float_copy():
    side = 2048  # 4 MP: a full-size float32 RGB copy would be 48 MB
    rgba = np.full((side, side, 4), 128, np.uint8)
    tracemalloc.start()
    try:
        colour_modes.over_white(rgba)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    # the result (3 B/px) and the alpha (1 B/px), plus bands of 256K pixels
    assert peak < side * side * 4 + 16 * 2**20, peak


def test_16_bit_png_decodes_without_float64(monkeypatch):
    from PIL import Image

    side = 1024  # a float64 copy: 8 MB; the old conversion made three
    grey = (np.arange(side * side, dtype=np.uint32).reshape(side, side) % 65536).astype(np.uint16)
    buf = io.BytesIO()
    Image.fromarray(grey).save(buf, "PNG")
    intake.decode_image(buf.getvalue())  # imports and caches first
    tracemalloc.start()
    try:
        decoded = intake.decode_image(buf.getvalue())
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert decoded.rgb.shape == (side, side, 3)
    assert peak < side * side * 8, peak  # the samples (2 B/px), the RGB (3 B/px), bands


def test_decode_cost_from_the_header():
    from tests.service.bad_inputs import png_rgba16

    data = png_rgba16(100)
    assert image_header.decode_cost(data, "PNG", (100, 100)) == (100 * 100 * 8, 4, 2)
    limits = intake.IntakeLimits(max_decode_bytes=100 * 100 * 8 - 1)
    with pytest.raises(intake.errors.DecodeTooCostly, match="the decode budget is 79999"):
        intake.check_bytes(data, limits)


def test_concurrent_decodes_are_capped(monkeypatch):
    """Six threads decode twelve images with a cap of 2: every decode is held inside the
    slot until the test has seen two inside and the other four waiting for a slot; no
    more than two are ever inside. No sleep: the test waits for those states."""
    from contextlib import contextmanager

    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(np.zeros((64, 64, 3), np.uint8)).save(buf, "PNG")
    data = buf.getvalue()
    inner_open, inner_slot = intake.open_image, intake.decode_slot
    state = {"now": 0, "max": 0, "waiting": 0, "done": 0}
    lock = threading.Lock()
    release = threading.Event()

    @contextmanager
    def watched_slot():
        with lock:
            state["waiting"] += 1
        with inner_slot():
            with lock:
                state["waiting"] -= 1
            yield

    def counting(*args, **kwargs):
        with lock:
            state["now"] += 1
            state["max"] = max(state["max"], state["now"])
        assert release.wait(30), "the test never released the decodes"
        with lock:
            state["now"] -= 1
            state["done"] += 1
        return inner_open(*args, **kwargs)

    monkeypatch.setattr(intake, "open_image", counting)
    monkeypatch.setattr(intake, "decode_slot", watched_slot)
    intake.set_max_decodes(2)
    with ThreadPoolExecutor(6) as pool:
        try:
            futures = [pool.submit(intake.decode_image, data) for _ in range(12)]
            wait_until(
                lambda: state["now"] == 2 and state["waiting"] == 4,
                30,
                "two decodes inside their slots, four waiting for one",
            )
            assert state["done"] == 0 and state["max"] == 2, state
        finally:
            release.set()
        decoded = [f.result(30) for f in futures]
    assert all(d.rgb.shape == (64, 64, 3) for d in decoded)
    assert state["max"] == 2 and state["done"] == 12, state
