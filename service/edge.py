"""The HTTP edge: uvicorn's settings, and a guard for what uvicorn has no knob for.

uvicorn (0.57) with httptools, the parser `uvicorn[standard]` installs, limits neither the
size nor the number of header fields nor the time a client takes to send them: a 200 MB
header was read whole, and a connection that sends its head a byte at a time
is kept for ever (its keep-alive timer runs only between requests). `GuardedHttpTools`
adds, per connection:

- the request head (request line + headers) at most `HAIRNET_MAX_HEADER_BYTES`: the bytes
  are counted before the parser sees them, the excess is never buffered; beyond: 431 and
  the connection closed;
- at most `HAIRNET_MAX_HEADERS` header fields: 431;
- a complete head within `HAIRNET_HEADER_TIMEOUT_S` of the connection's opening (or of the
  end of its last answer): else 408 (or, before any byte, nothing) and closed;
- admission from the head (`middleware.stack.edge_admission`): as soon as a head is
  parsed, before the app is started, a request that will use the CPU is admitted (its
  ticket goes to the app in the scope's state) or, with the budget full, answered the 503
  the middleware would give, and the connection closed without reading the body. A
  pipelined request (one behind an unfinished answer) is left to the middleware, so a
  ticket is never held by a request whose app may not run;
- one app start per turn of the event loop (`TurnStarts`): an admitted request's app runs
  the middleware, routing and form parsing on the loop before its first wait, and a
  burst's admitted requests started in one turn kept the heads that came in behind them
  unread (docs/BENCHMARKS.md, the bursts); started one a turn, the loop reads and refuses
  what has arrived between two starts;
- admitted apps start as the stage threads take them (`TurnStarts.add_gated`): at most
  `2 × cores` are between their start and their first stage thread at once. The others
  wait with their bodies unread (uvicorn pauses reading past 64 KB), so a burst's loop
  time goes to reading and refusing heads, not to parsing forms that would wait for a
  thread anyway. An app that waits for its body (a slow upload, `Expect: 100-continue`)
  gives its place up at that wait: the network, not the loop, holds it then.

uvicorn's own knobs set from the settings: `timeout_keep_alive` (`HAIRNET_KEEP_ALIVE_S`),
`limit_concurrency` (`HAIRNET_MAX_CONNECTIONS`; beyond it uvicorn answers 503 itself),
`h11_max_incomplete_event_size` (the same head limit, when h11 serves instead of httptools).
A body over the limit is the middleware's: its 413 says `Connection: close`, which makes
uvicorn close the connection after it instead of reading the rest.
"""

from __future__ import annotations

import asyncio
import json
import urllib.parse
import weakref
from collections import deque
from collections.abc import Callable
from functools import partial

from .cores import cpu_cores
from .settings import Settings

try:  # the guard needs httptools; without it uvicorn's h11 with its size knob serves
    import httptools
    from uvicorn.protocols.http.httptools_impl import HttpToolsProtocol
except ImportError:  # pragma: no cover - uvicorn[standard] installs httptools
    HttpToolsProtocol = None

HeadAdmission = Callable[[dict], "bytes | None"]  # a head's scope → an answer to write, or None

_REASONS = {408: b"Request Timeout", 431: b"Request Header Fields Too Large"}


def _error(status: int, code: str, message: str) -> bytes:
    body = json.dumps({"error": {"code": code, "message": message}}).encode()
    return b"".join(
        [
            b"HTTP/1.1 %d %s\r\n" % (status, _REASONS[status]),
            b"content-type: application/json\r\n",
            b"content-length: %d\r\n" % len(body),
            b"connection: close\r\n\r\n",
            body,
        ]
    )


class TurnStarts:
    """App starts, run one per turn of `loop` (each turn polls the sockets once, so what
    arrived meanwhile is read between two of them).

    `add(start)` runs `start()` in order. `add_gated(start)` runs `start(release)` once
    fewer than `max_starting` gated starts hold a place; `release()` (idempotent, on the
    loop's thread) gives the place back. Plain starts go first: a /healthz never waits
    behind admitted work.
    """

    def __init__(self, loop: asyncio.AbstractEventLoop, max_starting: int = 4) -> None:
        self.loop = loop
        self.max_starting = max_starting
        self.waiting: deque[Callable[[], None]] = deque()
        self.gated: deque[Callable[[Callable[[], None]], None]] = deque()
        self.starting = 0  # gated starts holding a place
        self.scheduled = False

    def add(self, start: Callable[[], None]) -> None:
        self.waiting.append(start)
        self._schedule()

    def add_gated(self, start: Callable[[Callable[[], None]], None]) -> None:
        self.gated.append(start)
        self._schedule()

    def _gate_open(self) -> bool:
        return bool(self.gated) and self.starting < self.max_starting

    def _ready(self) -> bool:
        return bool(self.waiting) or self._gate_open()

    def _schedule(self) -> None:
        if not self.scheduled and self._ready():
            self.scheduled = True
            self.loop.call_soon(self._turn)

    def _place(self) -> Callable[[], None]:
        self.starting += 1
        held = True

        def release() -> None:
            nonlocal held
            if held:
                held = False
                self.starting -= 1
                self._schedule()

        return release

    def _turn(self) -> None:
        self.scheduled = False
        try:
            if self.waiting:
                self.waiting.popleft()()
            elif self._gate_open():
                self.gated.popleft()(self._place())
        finally:
            self._schedule()  # a callback added now runs after the next poll


_turn_starts: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()  # loop → TurnStarts


def turn_starts(loop: asyncio.AbstractEventLoop) -> TurnStarts:
    if loop not in _turn_starts:  # two places a stage thread: one runs, one is ready next
        _turn_starts[loop] = TurnStarts(loop, max_starting=2 * cpu_cores())
    return _turn_starts[loop]


if HttpToolsProtocol is not None:

    class GuardedHttpTools(HttpToolsProtocol):
        """uvicorn's httptools protocol with head size, header count and head-time limits."""

        max_head_bytes = 65_536
        max_headers = 100
        head_timeout_s = 10.0
        admit_head: HeadAdmission | None = None

        def connection_made(self, transport) -> None:
            self._head_timer = None
            self._refusal: bytes | None = None
            self._answered_at_head = False
            super().connection_made(transport)
            self._head_begin()

        # ------------------------------------------------------------ head state
        def _head_begin(self) -> None:
            self._in_head = True
            self._head_bytes = 0
            self._head_fields = 0
            self._cancel_head_timer()
            self._head_timer = self.loop.call_later(self.head_timeout_s, self._head_timed_out)

        def _cancel_head_timer(self) -> None:
            if self._head_timer is not None:
                self._head_timer.cancel()
                self._head_timer = None

        def _head_timed_out(self) -> None:
            self._head_timer = None
            if not self._in_head or self.transport.is_closing():
                return
            if self._head_bytes:
                self.transport.write(
                    _error(
                        408,
                        "header_timeout",
                        f"the request head did not arrive within {self.head_timeout_s:g} s",
                    )
                )
            self.transport.close()

        def _refuse(self, data: bytes) -> None:
            self._cancel_head_timer()
            self._in_head = False
            if not self.transport.is_closing():
                self.transport.write(data)
                self.transport.close()

        def _too_large(self) -> bytes:
            return _error(
                431,
                "header_too_large",
                f"the request head is larger than the {self.max_head_bytes}-byte limit",
            )

        # ------------------------------------------------------------ protocol
        def data_received(self, data: bytes) -> None:
            if self.transport.is_closing():
                return
            if self._in_head:
                room = self.max_head_bytes - self._head_bytes
                if len(data) > room:
                    first, data = data[: max(room, 0)], data[max(room, 0) :]
                    self._head_bytes += len(first)
                    if first:
                        super().data_received(first)
                    if self._in_head:  # the head goes on past the limit
                        self._refuse(self._too_large())
                        return
                    if self.transport.is_closing():
                        return
                else:
                    self._head_bytes += len(data)
            super().data_received(data)

        def on_header(self, name: bytes, value: bytes) -> None:
            self._head_fields += 1
            if self._head_fields > self.max_headers:
                self._refusal = _error(
                    431,
                    "too_many_headers",
                    f"the request has more than {self.max_headers} header fields",
                )
                raise ValueError("too many header fields")  # stops the parser
            super().on_header(name, value)

        def send_400_response(self, msg: str) -> None:
            if self._refusal is not None:  # our own refusal stopped the parser
                self._refuse(self._refusal)
                return
            super().send_400_response(msg)

        def on_headers_complete(self) -> None:
            self._in_head = False
            self._cancel_head_timer()
            answer = self._head_answer()
            if answer is not None:
                self._answered_at_head = True  # the parser's further callbacks are ignored
                self.transport.write(answer)
                self.transport.close()
                return
            super().on_headers_complete()

        def _head_answer(self) -> bytes | None:
            """`admit_head` on the head's method, path, headers and state (no app yet)."""
            if self.admit_head is None or not self._app_will_run():
                return None
            path = httptools.parse_url(self.url).path.decode("ascii")
            if "%" in path:
                path = urllib.parse.unquote(path)
            scope = {
                "method": self.parser.get_method().decode("ascii"),
                "path": self.root_path + path,
                "headers": self.headers,
                "state": self.scope["state"],  # the ticket goes in the request's own state
            }
            return self.admit_head(scope)

        def _app_will_run(self) -> bool:
            """Whether uvicorn starts the app for this head at once, as
            `HttpToolsProtocol.on_headers_complete` decides: not for an upgrade, not beyond
            `limit_concurrency` (uvicorn's own 503), not behind an unfinished answer
            (pipelined: it waits, and the middleware admits it when it runs)."""
            limit = self.limit_concurrency
            return not (
                self.parser.should_upgrade()
                or (
                    limit is not None
                    and (len(self.connections) >= limit or len(self.tasks) >= limit)
                )
                or not (self.cycle is None or self.cycle.response_complete)
            )

        def _start_asgi_task(self, cycle, app) -> None:
            starts = turn_starts(self.loop)
            ticket = cycle.scope["state"].get("ticket")  # admitted at the head
            if ticket is None:
                starts.add(partial(HttpToolsProtocol._start_asgi_task, self, cycle, app))
            else:
                starts.add_gated(partial(self._start_admitted, cycle, app, ticket))

        def _start_admitted(self, cycle, app, ticket, release: Callable[[], None]) -> None:
            """Start an admitted app holding a place (`TurnStarts.add_gated`), given back
            when its first stage thread runs, when it waits for body bytes still to come,
            or when it ends, whichever is first."""
            loop = self.loop

            def from_stage_thread() -> None:
                try:
                    loop.call_soon_threadsafe(release)
                except RuntimeError:  # the loop has closed (shutdown): nothing to start
                    pass

            ticket.on_stage = from_stage_thread

            async def receive():
                if not cycle.message_event.is_set():
                    release()  # waiting on the network now
                return await cycle.receive()

            async def placed_app(scope, _receive, send):
                try:
                    return await app(scope, receive, send)
                finally:
                    release()

            HttpToolsProtocol._start_asgi_task(self, cycle, placed_app)

        def on_body(self, body: bytes) -> None:
            if not self._answered_at_head:
                super().on_body(body)

        def on_message_complete(self) -> None:
            if self._answered_at_head:
                return
            super().on_message_complete()
            self._in_head = True  # what follows is the next request's head
            self._head_bytes = 0
            self._head_fields = 0

        def on_response_complete(self) -> None:
            super().on_response_complete()
            if not self.transport.is_closing():
                self._head_begin()

        def connection_lost(self, exc) -> None:
            self._cancel_head_timer()
            super().connection_lost(exc)


def protocol_class(settings: Settings, admit_head: HeadAdmission | None = None):
    """The guarded protocol with the settings' limits and the app's head check (None
    without httptools)."""
    if HttpToolsProtocol is None:  # pragma: no cover
        return None
    return type(
        "HairNetHttpTools",
        (GuardedHttpTools,),
        {
            "max_head_bytes": settings.max_header_bytes,
            "max_headers": settings.max_headers,
            "head_timeout_s": settings.header_timeout_s,
            "admit_head": staticmethod(admit_head) if admit_head is not None else None,
        },
    )


def uvicorn_options(settings: Settings, admit_head: HeadAdmission | None = None) -> dict:
    """uvicorn.Config keyword arguments for the edge (`service.app.main` uses them)."""
    protocol = protocol_class(settings, admit_head)
    return {
        "http": protocol if protocol is not None else "h11",
        "h11_max_incomplete_event_size": settings.max_header_bytes,
        "timeout_keep_alive": settings.keep_alive_s,
        "limit_concurrency": settings.max_connections,
    }
