"""Prometheus metrics, one registry per app (tests build many apps in one process).

Names (all prefixed `hairnet_`):

| metric | type | labels |
|---|---|---|
| `requests_total` | counter | endpoint, status |
| `request_seconds` | histogram | endpoint, status |
| `queue_wait_seconds` | histogram | |
| `queue_depth` | gauge | |
| `batch_size` | histogram | |
| `batch_seconds` | histogram | |
| `stage_seconds` | histogram | stage: preprocess, queue, encoder, decoder, upsample, … |
| `errors_total` | counter | code (the JSON error code) |
| `dropped_total` | counter | reason (queue_full, deadline, cancelled) |
| `in_flight` | gauge | |
| `model_info` | gauge (1) | name, version, precision |
| `admission_total` | counter | stage (arrival, read, preprocess, model, …), result |
| `admitted` | gauge | (requests holding the admission budget) |
| `service_rate` | gauge | (completions per second, as Retry-After uses it) |

`admission_total`: result admitted, refused or expired; stage arrival, read, preprocess,
model, reconstruct, serialise (service/admission.py).
"""

from __future__ import annotations

from prometheus_client import (
    CONTENT_TYPE_LATEST,
    CollectorRegistry,
    Counter,
    Gauge,
    Histogram,
    generate_latest,
)

LATENCY_BUCKETS = (0.005, 0.01, 0.025, 0.05, 0.1, 0.15, 0.25, 0.5, 0.75, 1, 2, 5, 10, 30)
BATCH_BUCKETS = (1, 2, 3, 4, 6, 8, 12, 16, 24, 32, 64, 128, 256)


class Metrics:
    """The service's collectors; also the batcher's `Observer`."""

    content_type = CONTENT_TYPE_LATEST

    def __init__(self) -> None:
        self.registry = CollectorRegistry()
        r = self.registry
        self.requests = Counter(
            "hairnet_requests_total",
            "HTTP requests by endpoint and status.",
            ["endpoint", "status"],
            registry=r,
        )
        self.latency = Histogram(
            "hairnet_request_seconds",
            "HTTP request latency by endpoint and status.",
            ["endpoint", "status"],
            buckets=LATENCY_BUCKETS,
            registry=r,
        )
        self.wait = Histogram(
            "hairnet_queue_wait_seconds",
            "Time jobs wait in the batching queue.",
            buckets=LATENCY_BUCKETS,
            registry=r,
        )
        self.depth = Gauge("hairnet_queue_depth", "Jobs waiting for the model.", registry=r)
        self.batch_size = Histogram(
            "hairnet_batch_size", "Jobs per model batch.", buckets=BATCH_BUCKETS, registry=r
        )
        self.batch_seconds = Histogram(
            "hairnet_batch_seconds",
            "Wall time of one model batch.",
            buckets=LATENCY_BUCKETS,
            registry=r,
        )
        self.stage = Histogram(
            "hairnet_stage_seconds",
            "Time per pipeline stage and request.",
            ["stage"],
            buckets=LATENCY_BUCKETS,
            registry=r,
        )
        self.errors = Counter(
            "hairnet_errors_total", "Error answers by error code.", ["code"], registry=r
        )
        self.drops = Counter(
            "hairnet_dropped_total",
            "Jobs refused or dropped before model time.",
            ["reason"],
            registry=r,
        )
        self.in_flight = Gauge("hairnet_in_flight", "HTTP requests being served.", registry=r)
        self.admission = Counter(
            "hairnet_admission_total",
            "Requests admitted, refused or expired (cut at the deadline), per stage.",
            ["stage", "result"],
            registry=r,
        )
        self.admitted = Gauge(
            "hairnet_admitted", "Requests holding the admission budget.", registry=r
        )
        self.service_rate = Gauge(
            "hairnet_service_rate",
            "Measured completions per second (what Retry-After is computed from).",
            registry=r,
        )
        self.info = Gauge(
            "hairnet_model_info",
            "The loaded model (value 1).",
            ["name", "version", "precision"],
            registry=r,
        )
        self._children: dict[tuple, object] = {}  # (collector name, *labels) → its child

    # ------------------------------------------------------------------ observer
    def queue_depth(self, depth: int) -> None:
        self.depth.set(depth)

    def queue_wait(self, seconds: float) -> None:
        self.wait.observe(seconds)

    def batch(self, size: int, seconds: float) -> None:
        self.batch_size.observe(size)
        self.batch_seconds.observe(seconds)

    def dropped(self, reason: str) -> None:
        self.drops.labels(reason).inc()

    # ------------------------------------------------------------------ helpers
    def child(self, name: str, *labels: str):
        """`getattr(self, name).labels(*labels)`, kept: labels() looks up and locks on
        every call, microseconds a head on the path that refuses a burst."""
        key = (name, *labels)
        child = self._children.get(key)
        if child is None:
            child = self._children[key] = getattr(self, name).labels(*labels)
        return child

    def stages(self, timings: dict[str, float]) -> None:
        """timings : stage → seconds."""
        for stage, seconds in timings.items():
            self.stage.labels(stage).observe(seconds)

    def render(self) -> bytes:
        """The Prometheus text exposition of every collector."""
        return generate_latest(self.registry)
