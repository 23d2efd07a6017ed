"""`ServiceMiddleware`: the concerns of this package in order (keys, drain, content type,
declared length), then admission, then the route with its body counted; metrics around it
all (package docstring)."""

from __future__ import annotations

import time
from collections.abc import Callable
from functools import lru_cache

from starlette.types import ASGIApp, Message, Receive, Scope, Send

from ..admission import Overloaded
from .body_limits import (
    BODY_TYPES,
    body_limit,
    content_type_refusal,
    declared_length_refusal,
    limit_body,
    too_large,
)
from .drain import drain_refusal
from .keys import key_refusal
from .replies import Refusal, refusal_bytes, send_refusal, tag_version

ENDPOINTS = {"/reconstruct", "/interpolate", "/v1/model", "/healthz", "/readyz", "/metrics"}


def head_refusal(scope: Scope, headers: dict[str, str], settings, runtime) -> Refusal | None:
    """What the head alone refuses, in order: keys, drain, content type, declared length."""
    limit, what = body_limit(scope["path"], headers, settings)
    return (
        key_refusal(scope, headers, settings)
        or drain_refusal(scope["path"], runtime, settings)
        or content_type_refusal(scope, headers)
        or declared_length_refusal(headers, limit, what)
    )


def needs_admission(scope: Scope) -> bool:
    return scope.get("method") == "POST" and scope["path"] in BODY_TYPES


def overloaded(e: Overloaded) -> Refusal:
    return Refusal(503, "overloaded", e.message, {"Retry-After": str(e.retry_after)}, True)


@lru_cache(maxsize=64)  # a burst's refusals share a few messages; the JSON costs µs a head
def _overloaded_bytes(message: str, retry_after: int, version: str | None) -> bytes:
    return refusal_bytes(overloaded(Overloaded(message, retry_after)), version)


def edge_admission(fastapi_app) -> Callable[[Scope], bytes | None]:
    """For service/edge.py: admission as soon as a head is parsed, before uvicorn starts
    the app. Returns the 503 to write when the budget is full (None: let the app run; an
    admitted request's Ticket is then in `scope["state"]["ticket"]`, for the middleware).

    A burst is then refused at parse speed, not one app task per refusal, and it is
    admitted in arrival order (docs/BENCHMARKS.md, the bursts). Only a head the other
    checks pass is admitted here; the others are answered by the middleware as before.
    """

    def admit(scope: Scope) -> bytes | None:
        state = fastapi_app.state
        runtime = getattr(state, "runtime", None)
        admission = getattr(runtime, "admission", None)
        if admission is None or not needs_admission(scope):
            return None
        headers = {k.decode("latin-1").lower(): v.decode("latin-1") for k, v in scope["headers"]}
        if head_refusal(scope, headers, state.settings, runtime) is not None:
            return None
        try:
            scope["state"]["ticket"] = admission.admit()
        except Overloaded as e:
            metrics, path = state.metrics, scope["path"]
            metrics.child("errors", "overloaded").inc()
            metrics.child("requests", path, "503").inc()
            metrics.child("latency", path, "503").observe(0.0)
            return _overloaded_bytes(e.message, e.retry_after, runtime.version)
        return None

    return admit


class ServiceMiddleware:
    def __init__(self, app: ASGIApp, fastapi_app) -> None:
        self.app = app
        self.fastapi_app = fastapi_app  # for state: settings, metrics, runtime

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        state = self.fastapi_app.state
        settings, metrics = state.settings, state.metrics
        runtime = getattr(state, "runtime", None)
        version = runtime.version if runtime is not None else None
        path: str = scope["path"]
        endpoint = path if path in ENDPOINTS else "other"
        status_box = {"status": 500}
        t0 = time.perf_counter()
        metrics.in_flight.inc()

        async def send_counted(message: Message) -> None:
            if message["type"] == "http.response.start":
                status_box["status"] = message["status"]
            await send(message)

        try:
            await self._handle(scope, receive, send_counted, settings, runtime, version, path)
        finally:
            metrics.in_flight.dec()
            status = str(status_box["status"])
            metrics.requests.labels(endpoint, status).inc()
            metrics.latency.labels(endpoint, status).observe(time.perf_counter() - t0)

    async def _handle(self, scope, receive, send, settings, runtime, version, path) -> None:
        metrics = self.fastapi_app.state.metrics
        headers = {k.decode("latin-1").lower(): v.decode("latin-1") for k, v in scope["headers"]}

        async def refuse(refusal: Refusal) -> None:
            metrics.errors.labels(refusal.code).inc()
            await send_refusal(send, refusal, version)

        state = scope.setdefault("state", {})
        ticket = state.get("ticket")  # taken at the edge when uvicorn serves (edge.py)
        try:
            refusal = head_refusal(scope, headers, settings, runtime)
            if refusal is not None:
                await refuse(refusal)
                return
            admission = getattr(runtime, "admission", None)
            if ticket is None and needs_admission(scope) and admission is not None:
                try:
                    ticket = admission.admit()  # at arrival: the headers are in, no body read
                except Overloaded as e:
                    await refuse(overloaded(e))
                    return
                state["ticket"] = ticket
            limit, what = body_limit(path, headers, settings)
            limited_receive, guarded_send = limit_body(
                receive, send, limit, lambda: refuse(too_large(limit, what))
            )
            await self.app(scope, limited_receive, tag_version(guarded_send, version))
        finally:
            if ticket is not None:
                ticket.drop()
