"""An HTTP server that answers every request at its head and does nothing else: the burst
client's own floor (issue 14).

    python -m bench.refusing_server PORT [uvloop|asyncio]

POST → a 503 with `Retry-After: 1` and a JSON body the size of the service's; GET → a
200 (for the /healthz prober); the connection is closed after each answer. The same
burst sent to it and to the service in one run tells how much of a 503's latency is the
client's and the machine's (one asyncio client, opening and reading hundreds of sockets on
the same cores), and how much is the service's.
"""

from __future__ import annotations

import asyncio
import json
import sys

_BODY = json.dumps({"error": {"code": "overloaded", "message": "refused at its head " * 6}})
BUSY = (
    "HTTP/1.1 503 Service Unavailable\r\ncontent-type: application/json\r\nretry-after: 1\r\n"
    f"content-length: {len(_BODY)}\r\nconnection: close\r\n\r\n{_BODY}"
).encode()
OK = b"HTTP/1.1 200 OK\r\ncontent-type: application/json\r\ncontent-length: 2\r\n" \
    b"connection: close\r\n\r\n{}"  # fmt: skip


class RefuseAtHead(asyncio.Protocol):
    def connection_made(self, transport: asyncio.Transport) -> None:
        self.transport, self.head = transport, b""

    def data_received(self, data: bytes) -> None:
        self.head += data
        if b"\r\n\r\n" in self.head:
            self.transport.write(OK if self.head.startswith(b"GET") else BUSY)
            self.transport.close()


async def serve(port: int) -> None:
    loop = asyncio.get_running_loop()
    server = await loop.create_server(RefuseAtHead, "127.0.0.1", port, backlog=4096)
    await server.serve_forever()


if __name__ == "__main__":
    if (sys.argv[2:] or ["uvloop"])[0] == "uvloop":
        import uvloop

        uvloop.run(serve(int(sys.argv[1])))
    else:
        asyncio.run(serve(int(sys.argv[1])))
