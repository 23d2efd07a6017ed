"""Dependency aliases: routers take `RuntimeDep` / `SettingsDep`, tests override them.

The dependencies are coroutines: FastAPI runs a plain function dependency in a worker
thread, a hop per dependency per request for what is an attribute lookup."""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, Request

from .admission import Admission, Ticket
from .error_answers import ServiceError
from .runtime import Runtime
from .settings import Settings


async def get_app_settings(request: Request) -> Settings:
    """The settings the app was built with (`create_app(settings)`, else the environment)."""
    return request.app.state.settings


async def get_runtime(request: Request) -> Runtime:
    """The loaded runtime; 503 while the model loads.

    Draining is not refused here: the middleware turns new work away after SIGTERM, so a
    request that reaches this point was accepted before it and must still be served (its
    multipart body may have been read after the signal arrived).
    """
    runtime: Runtime | None = getattr(request.app.state, "runtime", None)
    if runtime is None or not (runtime.ready or runtime.draining):
        raise ServiceError(
            503,
            "not_ready",
            "the model is still loading; retry shortly",
            {"Retry-After": str(request.app.state.settings.retry_after_s)},
        )
    return runtime


async def get_ticket(request: Request) -> Ticket:
    """The request's admission ticket (deadline from arrival), taken by the middleware;
    a request that reached a route without one (an app mounted without the middleware)
    gets a fresh unbounded one."""
    ticket = request.scope.get("state", {}).get("ticket")
    if ticket is None:
        s = request.app.state.settings
        ticket = Admission(1 << 30, s.request_timeout_s, s.retry_after_s).admit()
    return ticket


SettingsDep = Annotated[Settings, Depends(get_app_settings)]
TicketDep = Annotated[Ticket, Depends(get_ticket)]
RuntimeDep = Annotated[Runtime, Depends(get_runtime)]
