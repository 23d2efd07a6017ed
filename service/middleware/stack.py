"""`ServiceMiddleware`: the concerns of this package in order (keys, drain, content type,
declared length), then admission, then the route with its body counted; metrics around it
all (package docstring)."""

from __future__ import annotations

import time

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
from .replies import Refusal, send_refusal, tag_version

ENDPOINTS = {"/reconstruct", "/interpolate", "/v1/model", "/healthz", "/readyz", "/metrics"}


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

        limit, what = body_limit(path, headers, settings)
        refusal = (
            key_refusal(scope, headers, settings)
            or drain_refusal(path, runtime, settings)
            or content_type_refusal(scope, headers)
            or declared_length_refusal(headers, limit, what)
        )
        if refusal is not None:
            await refuse(refusal)
            return

        ticket = None
        admission = getattr(runtime, "admission", None)
        if scope.get("method") == "POST" and path in BODY_TYPES and admission is not None:
            try:
                ticket = admission.admit()  # at arrival: the headers are in, no body read
            except Overloaded as e:
                await refuse(
                    Refusal(503, "overloaded", e.message, {"Retry-After": str(e.retry_after)}, True)
                )
                return
            scope.setdefault("state", {})["ticket"] = ticket
        limited_receive, guarded_send = limit_body(
            receive, send, limit, lambda: refuse(too_large(limit, what))
        )
        try:
            await self.app(scope, limited_receive, tag_version(guarded_send, version))
        finally:
            if ticket is not None:
                ticket.drop()
