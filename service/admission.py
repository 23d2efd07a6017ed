"""One admission point for all CPU work, at arrival (issue 14).

Every request that will use the CPU (`POST /reconstruct`, `POST /interpolate`: photo
preprocessing, orientation decoding, the model, reconstruction, export, serialisation) is
admitted or refused as soon as its headers have arrived, before its body is read (by the
HTTP edge as the head is parsed, service/edge.py; by the middleware when no edge runs, as
under TestClient), against one bounded budget: `capacity` requests in progress at once (default
`HAIRNET_WORKERS + HAIRNET_QUEUE_SIZE`, `HAIRNET_MAX_IN_FLIGHT` sets it). A request is also
refused when the service rate measured over the last completions says it could not finish
within its deadline ((in progress + 1) / rate > 0.8 × `HAIRNET_REQUEST_TIMEOUT_S`, only
while others are in progress: an idle server always admits). The rate is completions per
second of busy time (time with a request in progress), so idle gaps between requests do
not make it look slow. A refusal is an immediate 503 `overloaded` whose `Retry-After` is
the time the measured rate needs to free the excess.

An admitted request carries a `Ticket`: its arrival, its deadline (arrival +
`HAIRNET_REQUEST_TIMEOUT_S`) and a reference count. Each stage boundary checks the deadline
(`Ticket.check`): past it the request is cut there (504, counted `expired` for that stage)
and never answered late. A stage thread that outlives its request (cut at the deadline
while running) holds a reference, so the budget is given back only when the CPU really is
free again.

Metrics: `hairnet_admission_total{stage, result}` (result: admitted, refused, expired;
stage: arrival, read, preprocess, model, reconstruct, serialise), `hairnet_admitted`
(requests in progress), `hairnet_service_rate` (completions per second).
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

from .inference.job_errors import DeadlineExceeded

PREDICT_FRACTION = 0.8  # admit while the predicted finish lies within 80 % of the deadline
RATE_WINDOW = 64  # completions the service rate is measured over
RATE_MAX_AGE_S = 60.0  # an older measurement is not trusted any more
MAX_RETRY_AFTER_S = 300


class Overloaded(Exception):
    """Refused at arrival: the budget is full or the deadline could not be met."""

    def __init__(self, message: str, retry_after: int):
        super().__init__(message)
        self.message, self.retry_after = message, retry_after


@dataclass(eq=False)
class Ticket:
    """One admitted request: arrival and deadline (time.monotonic seconds)."""

    admission: Admission
    arrival: float
    deadline: float
    _refs: int = 1
    _lock: threading.Lock = field(default_factory=threading.Lock, repr=False)
    # called once, from the thread of the request's first stage (the edge's start gate)
    on_stage: Callable[[], None] | None = field(default=None, repr=False)

    def remaining(self) -> float:
        return self.deadline - time.monotonic()

    def check(self, stage: str) -> None:
        """At a stage boundary: past the deadline → cut here (DeadlineExceeded)."""
        if time.monotonic() >= self.deadline:
            self.admission.count(stage, "expired")
            raise DeadlineExceeded()
        self.admission.count(stage, "admitted")

    def stage_runs(self) -> None:
        """A stage thread has begun this request's work (`on_stage`'s moment)."""
        hook, self.on_stage = self.on_stage, None
        if hook is not None:
            hook()

    def expired(self, stage: str) -> None:
        self.admission.count(stage, "expired")

    def hold(self) -> None:
        """A stage thread starts: the budget stays taken until it `drop`s."""
        with self._lock:
            self._refs += 1

    def drop(self) -> None:
        with self._lock:
            self._refs -= 1
            done = self._refs == 0
        if done:
            self.admission._release()


class Admission:
    """The bounded budget of requests in progress, and the measured service rate."""

    def __init__(self, capacity: int, timeout_s: float, retry_after_s: int, metrics=None) -> None:
        self.capacity, self.timeout_s = capacity, timeout_s
        self.default_retry_after = retry_after_s
        self.metrics = metrics
        self.active = 0
        self._done: deque[float] = deque(maxlen=RATE_WINDOW)  # busy clock at completions
        self._last_done = -math.inf  # time.monotonic() of the last completion
        self._busy_total = 0.0  # busy seconds before the current busy period
        self._busy_since = 0.0  # start of the current busy period (while active > 0)
        self._lock = threading.Lock()

    # ------------------------------------------------------------------ metrics
    def count(self, stage: str, result: str) -> None:
        if self.metrics is not None:
            self.metrics.child("admission", stage, result).inc()

    def _gauges(self) -> None:
        if self.metrics is not None:
            self.metrics.admitted.set(self.active)
            self.metrics.service_rate.set(self.rate() or 0.0)

    # ------------------------------------------------------------------ rate
    def _busy_clock(self, now: float) -> float:
        """Seconds during which at least one request was in progress, up to `now`."""
        return self._busy_total + (now - self._busy_since if self.active > 0 else 0.0)

    def rate(self, now: float | None = None) -> float | None:
        """Completions per busy second over the last `RATE_WINDOW` completions (None: not
        measured yet, or not recently)."""
        now = time.monotonic() if now is None else now
        done = list(self._done)
        if len(done) < 4 or now - self._last_done > RATE_MAX_AGE_S:
            return None
        span = done[-1] - done[0]
        return (len(done) - 1) / span if span > 0 else None

    def record(self, busy_clock: float, when: float | None = None) -> None:
        """One completion at this busy-clock reading (tests use it to set a rate)."""
        self._done.append(busy_clock)
        self._last_done = time.monotonic() if when is None else when

    def retry_after(self, now: float | None = None) -> int:
        """Seconds until the measured rate has freed the excess (the setting without one)."""
        rate = self.rate(now)
        if rate is None:
            return self.default_retry_after
        fits = min(self.capacity, rate * self.timeout_s * PREDICT_FRACTION)
        excess = max(self.active + 1 - fits, 1.0)
        return int(min(max(math.ceil(excess / rate), 1), MAX_RETRY_AFTER_S))

    # ------------------------------------------------------------------ admit
    def _refusal(self, now: float) -> Overloaded | None:
        """Why a request arriving now would be refused (None: it fits); under the lock."""
        rate = self.rate(now)
        full = self.active >= self.capacity
        late = (
            rate is not None
            and self.active > 0
            and (self.active + 1) / rate > self.timeout_s * PREDICT_FRACTION
        )
        if not (full or late):
            return None
        retry = self.retry_after(now)
        if full:
            why = f"the server is at capacity ({self.capacity} requests in progress)"
        else:
            why = (
                f"{self.active} requests in progress at {rate:.1f}/s would not finish "
                f"within the {self.timeout_s:g} s deadline"
            )
        return Overloaded(f"{why}; retry after {retry} s", retry)

    def admit(self, arrival: float | None = None) -> Ticket:
        """A ticket for a new request, or Overloaded (immediately; nothing waits here)."""
        now = time.monotonic() if arrival is None else arrival
        with self._lock:
            refused = self._refusal(now)
            if refused is None:
                if self.active == 0:
                    self._busy_since = now
                self.active += 1
        if refused is not None:
            self.count("arrival", "refused")
            raise refused
        self.count("arrival", "admitted")
        self._gauges()
        return Ticket(self, now, now + self.timeout_s)

    def _release(self) -> None:
        with self._lock:
            now = time.monotonic()
            self.record(self._busy_clock(now), now)
            self.active -= 1
            if self.active == 0:
                self._busy_total += now - self._busy_since
        self._gauges()
