"""What the middleware sends itself: its refusals (the one error body, `Connection: close`
where the rest of the body must not be read) and `X-Model-Version` on every answer."""

from __future__ import annotations

import json
from dataclasses import dataclass
from http import HTTPStatus

from starlette.types import Message, Send

from ..error_answers import error_body


@dataclass(frozen=True)
class Refusal:
    """An answer given instead of the route's: status, error code (also its
    `hairnet_errors_total` label), message, extra headers; close: `Connection: close`
    (uvicorn then closes the connection after this answer, reading no more)."""

    status: int
    code: str
    message: str
    headers: dict[str, str] | None = None
    close: bool = False


def refusal_answer(refusal: Refusal, version: str | None) -> tuple[list, bytes]:
    """(raw header pairs, body) of a refusal's answer."""
    body = json.dumps(error_body(refusal.code, refusal.message)).encode()
    raw = [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode())]
    if refusal.close:
        raw.append((b"connection", b"close"))
    for k, v in (refusal.headers or {}).items():
        raw.append((k.lower().encode(), v.encode()))
    if version:
        raw.append((b"x-model-version", version.encode()))
    return raw, body


async def send_refusal(send: Send, refusal: Refusal, version: str | None) -> None:
    raw, body = refusal_answer(refusal, version)
    await send({"type": "http.response.start", "status": refusal.status, "headers": raw})
    await send({"type": "http.response.body", "body": body})


def refusal_bytes(refusal: Refusal, version: str | None) -> bytes:
    """The whole HTTP/1.1 answer, for the edge to write to the socket itself."""
    raw, body = refusal_answer(refusal, version)
    head = [b"HTTP/1.1 %d %s" % (refusal.status, HTTPStatus(refusal.status).phrase.encode())]
    head += [k + b": " + v for k, v in raw]
    return b"\r\n".join(head) + b"\r\n\r\n" + body


def tag_version(send: Send, version: str | None) -> Send:
    """`send` with `X-Model-Version` added to the answer's headers."""

    async def send_tagged(message: Message) -> None:
        if message["type"] == "http.response.start" and version:
            message = dict(message)
            message["headers"] = [
                *message.get("headers", []),
                (b"x-model-version", version.encode()),
            ]
        await send(message)

    return send_tagged
