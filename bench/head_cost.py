"""The Python cost of one refused head at the edge, in process, no sockets (issue 14).

    python -m bench.head_cost [--model DIR] [-n 2000] [--rounds 3]

A burst's refusals are the event loop's own work (docs/BENCHMARKS.md, the bursts): each
refused head costs the protocol's objects, the head's parsing and the admission's
answer, then a write and a close. This times the Python part with the admission full,
on the edge `python -m service` runs (`service.edge`, `middleware.stack.edge_admission`),
writing to a transport that only keeps the bytes: per head, the median of -n, for
`connect` (uvicorn's protocol made and connected), `head` (a photo upload's head and
body given to it: parsed, admitted or refused, answered) and `admit` (the admission
function alone). Much steadier than a burst through sockets; use it to compare trees.
"""

from __future__ import annotations

import argparse
import asyncio
import statistics
import time

HEAD = (
    b"POST /reconstruct HTTP/1.1\r\nHost: 127.0.0.1:8000\r\nAccept: */*\r\n"
    b"Accept-Encoding: gzip, deflate\r\nConnection: close\r\nUser-Agent: python-httpx/0.28\r\n"
    b"Content-Length: 100000\r\nContent-Type: multipart/form-data; boundary=0123456789abcdef\r\n"
    b"\r\n"
)
BODY = b"x" * 100_000


class KeepingTransport(asyncio.Transport):
    """A transport that keeps what is written and notes the close."""

    def __init__(self) -> None:
        super().__init__()
        self.written: list[bytes] = []
        self.closed = False

    def get_extra_info(self, name, default=None):
        return {"sockname": ("127.0.0.1", 8000), "peername": ("127.0.0.1", 50000)}.get(
            name, default
        )

    def write(self, data) -> None:
        self.written.append(bytes(data))

    def close(self) -> None:
        self.closed = True

    def is_closing(self) -> bool:
        return self.closed

    def pause_reading(self) -> None:
        pass

    def resume_reading(self) -> None:
        pass


async def measure(model: str | None, n: int, rounds: int) -> None:
    import uvicorn
    from uvicorn.server import ServerState

    from bench._common import model_dir
    from service import edge
    from service.app import create_app
    from service.middleware.stack import edge_admission
    from service.settings import Settings

    settings = Settings(model_dir=model_dir(model))
    app = create_app(settings)
    async with app.router.lifespan_context(app):
        admission = app.state.runtime.admission
        admission.active = admission.capacity  # full: every head is refused
        admit = edge_admission(app)
        config = uvicorn.Config(
            app, log_level="warning", access_log=False, **edge.uvicorn_options(settings, admit)
        )
        config.load()
        state, loop = ServerState(), asyncio.get_running_loop()
        scope = {
            "method": "POST",
            "path": "/reconstruct",
            "headers": [
                (b"host", b"127.0.0.1"),
                (b"content-type", b"multipart/form-data; boundary=0123456789abcdef"),
                (b"content-length", b"100000"),
            ],
            "state": {},
        }
        print(f"model {settings.model_dir}; µs per refused head, median of {n}")
        print(f"{'round':>6} {'connect':>8} {'head':>8} {'admit':>8}")
        for r in range(rounds):
            connect, head, alone = [], [], []
            for _ in range(n):
                t0 = time.perf_counter()
                protocol = config.http_protocol_class(
                    config=config, server_state=state, app_state={}, _loop=loop
                )
                transport = KeepingTransport()
                protocol.connection_made(transport)
                t1 = time.perf_counter()
                protocol.data_received(HEAD + BODY)
                t2 = time.perf_counter()
                assert transport.closed and transport.written[0].startswith(b"HTTP/1.1 503")
                protocol.connection_lost(None)
                connect.append(t1 - t0)
                head.append(t2 - t1)
            for _ in range(n):
                t0 = time.perf_counter()
                assert admit(dict(scope, state={})) is not None
                alone.append(time.perf_counter() - t0)
            row = [statistics.median(x) * 1e6 for x in (connect, head, alone)]
            print(f"{r:>6} " + " ".join(f"{x:>8.1f}" for x in row))
        admission.active = 0


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--model", default=None, help="model folder (default: models/hairnet-v1)")
    p.add_argument("-n", type=int, default=2000, help="heads timed per round")
    p.add_argument("--rounds", type=int, default=3)
    a = p.parse_args()
    asyncio.run(measure(a.model, a.n, a.rounds))


if __name__ == "__main__":
    main()
