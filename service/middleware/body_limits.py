"""Request bodies: their content type (415 before the body is read) and their size
(`HAIRNET_MAX_BODY_BYTES`; `HAIRNET_MAX_JSON_BYTES` for a JSON body): a declared
Content-Length above the limit gets 413 before anything is read, a chunked body is counted
as it streams and answered 413 as soon as it passes the limit."""

from __future__ import annotations

from collections.abc import Awaitable, Callable

from starlette.types import Message, Receive, Scope, Send

from ..settings import Settings
from .replies import Refusal

BODY_TYPES = {
    "/reconstruct": ("multipart/form-data",),
    "/interpolate": ("application/json", "multipart/form-data"),
}


def ctype_of(headers: dict[str, str]) -> str:
    return headers.get("content-type", "").split(";")[0].strip().lower()


def content_type_refusal(scope: Scope, headers: dict[str, str]) -> Refusal | None:
    """415 for a POST body of a type its path does not take."""
    path = scope["path"]
    if scope.get("method") == "POST" and path in BODY_TYPES:
        ctype = ctype_of(headers)
        if ctype not in BODY_TYPES[path]:
            return Refusal(
                415,
                "unsupported_media_type",
                f"POST {path} takes {' or '.join(BODY_TYPES[path])}"
                + (f", got {ctype}" if ctype else " (no Content-Type given)"),
            )
    return None


def body_limit(path: str, headers: dict[str, str], settings: Settings) -> tuple[int, str]:
    """(the body's limit in bytes, what the 413 calls the body)."""
    if path == "/interpolate" and ctype_of(headers) == "application/json":
        return min(settings.max_body_bytes, settings.max_json_bytes), "JSON body"
    return settings.max_body_bytes, "request body"


def too_large(limit: int, what: str) -> Refusal:
    return Refusal(
        413, "too_large", f"the {what} is larger than the {limit}-byte limit", close=True
    )


def declared_length_refusal(headers: dict[str, str], limit: int, what: str) -> Refusal | None:
    """400 for a Content-Length that is not a number, 413 for one above the limit."""
    declared = headers.get("content-length")
    if declared is None:
        return None
    try:
        too_big = int(declared) > limit
    except ValueError:
        return Refusal(400, "bad_request", "Content-Length is not a number")
    return too_large(limit, what) if too_big else None


def limit_body(
    receive: Receive, send: Send, limit: int, refuse: Callable[[], Awaitable[None]]
) -> tuple[Receive, Send]:
    """`receive` counting the streamed body, and `send`: once the body passes `limit`, the
    route's answer is swallowed and `refuse()` answers (413) in its place."""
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

    async def guarded_send(message: Message) -> None:
        if seen["exceeded"]:
            if message["type"] == "http.response.start" and not seen["started"]:
                seen["started"] = True
                await refuse()
            return  # swallow the route's own answer
        if message["type"] == "http.response.start":
            seen["started"] = True
        await send(message)

    return limited_receive, guarded_send
