"""Draining: after SIGTERM the API paths answer 503 `shutting_down` at once (accepted
requests still finish; `service.deps.get_runtime` serves them)."""

from __future__ import annotations

from ..settings import Settings
from .keys import is_api
from .replies import Refusal


def drain_refusal(path: str, runtime, settings: Settings) -> Refusal | None:
    if is_api(path) and runtime is not None and runtime.draining:
        return Refusal(
            503,
            "shutting_down",
            "the server is shutting down and accepts no new work; retry",
            {"Retry-After": str(settings.retry_after_s)},
        )
    return None
