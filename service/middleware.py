"""One pure-ASGI middleware for what every request needs before and after its route:

- API keys (`HAIRNET_API_KEYS`): the API paths need `X-API-Key: KEY` or
  `Authorization: Bearer KEY`, else 401; probes, metrics, docs and the web page stay open;
- body limit (`HAIRNET_MAX_BODY_BYTES`; `HAIRNET_MAX_JSON_BYTES` for a JSON body): a
  declared Content-Length above it gets 413 before anything is read; a chunked body is
  counted as it streams and answered 413 as soon as it passes the limit; every 413 carries
  `Connection: close`, so uvicorn closes the connection instead of reading the rest;
- draining: after SIGTERM the API paths answer 503 `shutting_down` at once;
- content types: a POST body of the wrong type gets 415 before it is read;
- admission (service/admission.py): a POST that will use the CPU is admitted against the
  one bounded budget before its body is read, or answered 503 `overloaded` with a
  Retry-After from the measured service rate (and `Connection: close`); its `Ticket`
  (deadline from arrival) is `scope["state"]["ticket"]`, given back when the answer is out;
- metrics: requests and latency by endpoint and status, requests in flight;
- `X-Model-Version` on every answer.
"""

from __future__ import annotations

import hmac
import json
import time

from starlette.types import ASGIApp, Message, Receive, Scope, Send

from .admission import Overloaded
from .errors import error_body

API_PATHS = ("/reconstruct", "/interpolate", "/v1/")
BODY_TYPES = {
    "/reconstruct": ("multipart/form-data",),
    "/interpolate": ("application/json", "multipart/form-data"),
}
ENDPOINTS = {"/reconstruct", "/interpolate", "/v1/model", "/healthz", "/readyz", "/metrics"}


def ctype_of(headers: dict[str, str]) -> str:
    return headers.get("content-type", "").split(";")[0].strip().lower()


def is_api(path: str) -> bool:
    return path in ("/reconstruct", "/interpolate") or path.startswith("/v1/")


class ServiceMiddleware:
    def __init__(self, app: ASGIApp, fastapi_app) -> None:
        self.app = app
        self.fastapi_app = fastapi_app  # for state: settings, metrics, runtime

    async def _reply(
        self,
        send: Send,
        status: int,
        code: str,
        message: str,
        headers: dict[str, str] | None = None,
        version: str | None = None,
        close: bool = False,
    ) -> None:
        body = json.dumps(error_body(code, message)).encode()
        raw = [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode())]
        if close:  # uvicorn then closes the connection after this answer, reading no more
            raw.append((b"connection", b"close"))
        for k, v in (headers or {}).items():
            raw.append((k.lower().encode(), v.encode()))
        if version:
            raw.append((b"x-model-version", version.encode()))
        await send({"type": "http.response.start", "status": status, "headers": raw})
        await send({"type": "http.response.body", "body": body})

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
        api = is_api(path)

        if api and settings.api_keys and scope.get("method") != "OPTIONS":
            key = headers.get("x-api-key")
            auth = headers.get("authorization", "")
            if key is None and auth.lower().startswith("bearer "):
                key = auth[7:].strip()
            if not key:
                metrics.errors.labels("unauthorized").inc()
                await self._reply(
                    send,
                    401,
                    "unauthorized",
                    "an API key is required: send it as X-API-Key",
                    {"WWW-Authenticate": "Bearer"},
                    version,
                )
                return
            if not any(hmac.compare_digest(key.encode(), k.encode()) for k in settings.api_keys):
                metrics.errors.labels("unauthorized").inc()
                await self._reply(
                    send,
                    401,
                    "unauthorized",
                    "the API key is not valid",
                    {"WWW-Authenticate": "Bearer"},
                    version,
                )
                return

        if api and runtime is not None and runtime.draining:
            metrics.errors.labels("shutting_down").inc()
            await self._reply(
                send,
                503,
                "shutting_down",
                "the server is shutting down and accepts no new work; retry",
                {"Retry-After": str(settings.retry_after_s)},
                version,
            )
            return

        if scope.get("method") == "POST" and path in BODY_TYPES:
            ctype = ctype_of(headers)
            if ctype not in BODY_TYPES[path]:
                metrics.errors.labels("unsupported_media_type").inc()
                await self._reply(
                    send,
                    415,
                    "unsupported_media_type",
                    f"POST {path} takes {' or '.join(BODY_TYPES[path])}"
                    + (f", got {ctype}" if ctype else " (no Content-Type given)"),
                    version=version,
                )
                return

        limit = settings.max_body_bytes
        what = "request body"
        if path == "/interpolate" and ctype_of(headers) == "application/json":
            limit, what = min(limit, settings.max_json_bytes), "JSON body"

        async def refuse_too_large() -> None:
            metrics.errors.labels("too_large").inc()
            await self._reply(
                send,
                413,
                "too_large",
                f"the {what} is larger than the {limit}-byte limit",
                version=version,
                close=True,
            )

        declared = headers.get("content-length")
        if declared is not None:
            try:
                too_big = int(declared) > limit
            except ValueError:
                metrics.errors.labels("bad_request").inc()
                await self._reply(
                    send, 400, "bad_request", "Content-Length is not a number", version=version
                )
                return
            if too_big:
                await refuse_too_large()
                return

        ticket = None
        admission = getattr(runtime, "admission", None)
        if scope.get("method") == "POST" and path in BODY_TYPES and admission is not None:
            try:
                ticket = admission.admit()  # at arrival: the headers are in, no body read
            except Overloaded as e:
                metrics.errors.labels("overloaded").inc()
                await self._reply(
                    send,
                    503,
                    "overloaded",
                    e.message,
                    {"Retry-After": str(e.retry_after)},
                    version,
                    close=True,
                )
                return
            scope.setdefault("state", {})["ticket"] = ticket
        try:
            await self._serve(scope, receive, send, limit, refuse_too_large, version)
        finally:
            if ticket is not None:
                ticket.drop()

    async def _serve(self, scope, receive, send, limit, refuse_too_large, version) -> None:
        seen = {"bytes": 0, "exceeded": False, "started": False}

        async def limited_receive() -> Message:
            message = await receive()
            if message["type"] == "http.request":
                seen["bytes"] += len(message.get("body", b""))
                if seen["bytes"] > limit:
                    seen["exceeded"] = True
                    # end the body here: the route sees a short body and fails; its answer
                    # is replaced by the 413 below
                    return {"type": "http.request", "body": b"", "more_body": False}
            return message

        async def send_tagged(message: Message) -> None:
            if seen["exceeded"]:
                if message["type"] == "http.response.start" and not seen["started"]:
                    seen["started"] = True
                    await refuse_too_large()
                return  # swallow the route's own answer
            if message["type"] == "http.response.start":
                seen["started"] = True
                if version:
                    message = dict(message)
                    message["headers"] = [
                        *message.get("headers", []),
                        (b"x-model-version", version.encode()),
                    ]
            await send(message)

        await self.app(scope, limited_receive, send_tagged)
