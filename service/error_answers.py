"""One JSON error shape for every failure: `{"error": {"code": ..., "message": ...}}`.

`code` is a fixed machine-readable word, `message` a specific sentence for a person (tests
assert both). Bad input always maps to a 4xx; a 5xx means the server failed (500), is
overloaded or draining (503, with Retry-After) or ran out of time (504).
"""

from __future__ import annotations

import logging

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException as StarletteHTTPException

from .inference.job_errors import BatchFailed, DeadlineExceeded, QueueFull, ShuttingDown
from .preprocess.errors import PreprocessError

log = logging.getLogger("hairnet.service")

HTTP_CODES = {
    400: "bad_request",
    401: "unauthorized",
    404: "not_found",
    405: "method_not_allowed",
    413: "too_large",
    415: "unsupported_media_type",
    422: "invalid_parameter",
    503: "unavailable",
}


class ServiceError(Exception):
    """An error answer: HTTP status, fixed code, specific message, optional headers."""

    def __init__(self, status: int, code: str, message: str, headers: dict[str, str] | None = None):
        super().__init__(message)
        self.status, self.code, self.message = status, code, message
        self.headers = headers or {}


def error_body(code: str, message: str) -> dict:
    return {"error": {"code": code, "message": message}}


def error_response(
    status: int, code: str, message: str, headers: dict[str, str] | None = None
) -> JSONResponse:
    return JSONResponse(error_body(code, message), status_code=status, headers=headers)


def invalid(message: str) -> ServiceError:
    """422 invalid_parameter."""
    return ServiceError(422, "invalid_parameter", message)


def _field(loc: tuple) -> str:
    parts = [str(p) for p in loc if p not in ("body", "query", "path", "header", "form")]
    return ".".join(parts) or "request"


def validation_message(exc: RequestValidationError) -> str:
    """The first validation problem as 'field: what is wrong' (plus a count of others)."""
    errors = exc.errors()
    if not errors:
        return "the request is invalid"
    first = errors[0]
    where = _field(tuple(first.get("loc", ())))
    kind = first.get("type", "")
    if kind == "missing":
        text = f"{where} is required"
    elif kind == "json_invalid":
        text = "the request body is not valid JSON"
    elif "Expected UploadFile" in str(first.get("msg", "")):
        text = f"{where} must be an uploaded file (multipart file field), not text"
    else:
        text = f"{where}: {first.get('msg', 'invalid value')}"
    if len(errors) > 1:
        text += f" (and {len(errors) - 1} more problem{'s' if len(errors) > 2 else ''})"
    return text


def install(app: FastAPI) -> None:
    """Register the handlers that give every error the one shape."""

    def count(request: Request, code: str) -> None:
        metrics = getattr(request.app.state, "metrics", None)
        if metrics is not None:
            metrics.errors.labels(code).inc()

    @app.exception_handler(ServiceError)
    async def _service(request: Request, exc: ServiceError) -> JSONResponse:
        count(request, exc.code)
        return error_response(exc.status, exc.code, exc.message, exc.headers)

    @app.exception_handler(RequestValidationError)
    async def _validation(request: Request, exc: RequestValidationError) -> JSONResponse:
        count(request, "invalid_parameter")
        return error_response(422, "invalid_parameter", validation_message(exc))

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, exc: StarletteHTTPException) -> JSONResponse:
        code = HTTP_CODES.get(exc.status_code, "error")
        if exc.status_code == 404:
            message = f"no such endpoint: {request.method} {request.url.path}"
        elif exc.status_code == 405:
            message = f"{request.method} is not allowed on {request.url.path}"
        else:
            message = str(exc.detail)
        count(request, code)
        return error_response(exc.status_code, code, message, getattr(exc, "headers", None))

    @app.exception_handler(PreprocessError)
    async def _preprocess(request: Request, exc: PreprocessError) -> JSONResponse:
        status = exc.status if 400 <= exc.status < 600 else 422
        count(request, exc.code)
        headers = {"Retry-After": str(request.app.state.settings.retry_after_s)}
        return error_response(status, exc.code, exc.message, headers if status == 503 else None)

    @app.exception_handler(QueueFull)
    async def _full(request: Request, exc: QueueFull) -> JSONResponse:
        s = request.app.state.settings
        count(request, "overloaded")
        runtime = getattr(request.app.state, "runtime", None)
        admission = getattr(runtime, "admission", None)
        retry = admission.retry_after() if admission is not None else s.retry_after_s
        return error_response(
            503,
            "overloaded",
            f"the model queue is full ({s.queue_size} jobs waiting); retry after {retry} s",
            {"Retry-After": str(retry)},
        )

    @app.exception_handler(ShuttingDown)
    async def _draining(request: Request, exc: ShuttingDown) -> JSONResponse:
        count(request, "shutting_down")
        return error_response(
            503,
            "shutting_down",
            "the server is shutting down and accepts no new work; retry",
            {"Retry-After": str(request.app.state.settings.retry_after_s)},
        )

    @app.exception_handler(DeadlineExceeded)
    async def _deadline(request: Request, exc: DeadlineExceeded) -> JSONResponse:
        s = request.app.state.settings
        count(request, "deadline_exceeded")
        return error_response(
            504,
            "deadline_exceeded",
            f"the request did not finish within its {s.request_timeout_s:g} s deadline",
        )

    @app.exception_handler(BatchFailed)
    async def _batch(request: Request, exc: BatchFailed) -> JSONResponse:
        log.error("model batch failed: %s", exc)
        count(request, "inference_failed")
        return error_response(
            500,
            "inference_failed",
            "the model failed on the batch that held this request; retry",
        )

    @app.exception_handler(Exception)
    async def _internal(request: Request, exc: Exception) -> JSONResponse:
        log.exception("unhandled error on %s %s", request.method, request.url.path)
        count(request, "internal")
        return error_response(500, "internal", "internal server error")
