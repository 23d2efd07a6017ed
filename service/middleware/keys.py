"""API keys: the API paths need `X-API-Key: KEY` or `Authorization: Bearer KEY` when
`HAIRNET_API_KEYS` is set; probes, metrics, docs and the web page stay open."""

from __future__ import annotations

import hmac

from starlette.types import Scope

from ..settings import Settings
from .replies import Refusal


def is_api(path: str) -> bool:
    return path in ("/reconstruct", "/interpolate") or path.startswith("/v1/")


def key_refusal(scope: Scope, headers: dict[str, str], settings: Settings) -> Refusal | None:
    """401 for an API request without a valid key (CORS preflights pass)."""
    if not (is_api(scope["path"]) and settings.api_keys and scope.get("method") != "OPTIONS"):
        return None
    key = headers.get("x-api-key")
    auth = headers.get("authorization", "")
    if key is None and auth.lower().startswith("bearer "):
        key = auth[7:].strip()
    if not key:
        return Refusal(
            401,
            "unauthorized",
            "an API key is required: send it as X-API-Key",
            {"WWW-Authenticate": "Bearer"},
        )
    if not any(hmac.compare_digest(key.encode(), k.encode()) for k in settings.api_keys):
        return Refusal(
            401, "unauthorized", "the API key is not valid", {"WWW-Authenticate": "Bearer"}
        )
    return None
