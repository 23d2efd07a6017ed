"""N HTTP requests sent at once by one thread, each answer timed twice (issue 14's bursts).

One client on the same two cores as the server cannot be N independent clients: while it
writes the other requests' bodies, an answer that has already arrived waits in its socket
unread, and that wait is the client's, not the server's. So every answer is timed

    latency : from its request's first write to the end of its answer, as the client read it;
    arrival : from that write to the moment the kernel received the answer's first bytes
        (`SO_TIMESTAMPNS` on the socket: the time stamped on the packet as it came in),
        which is what a client that had nothing else to do would have seen.

The connections are opened first (and given `settle_s` to be accepted: a server accepts
hundreds of connections more slowly than one client opens them, and a head sent on a
connection it has not yet accepted waits for that), then every request is started in one
pass; the answer
ends at EOF (the requests say `Connection: close`). With `expect` each request sends its
head with `Expect: 100-continue` and its body only after `100 Continue`; a request answered
before that sends no body.
"""

from __future__ import annotations

import errno
import selectors
import socket
import struct
import time
from dataclasses import dataclass, field

_STAMP = struct.Struct("@qq")  # struct timespec: seconds, nanoseconds
# Linux's value (asm-generic/socket.h); Python's socket module does not name it
SO_TIMESTAMPNS = getattr(socket, "SO_TIMESTAMPNS", 35)


@dataclass
class Answer:
    """One request's outcome: status (int, or the error's name), seconds, the Retry-After."""

    status: int | str
    latency_s: float
    arrival_s: float | None
    retry_after: str | None


@dataclass
class _Conn:
    sock: socket.socket
    pending: memoryview  # what is still to be written
    body: bytes | None  # written after a 100 Continue (expect), else None
    t0_ns: int = 0
    first_ns: int | None = None  # kernel stamp of the answer's first bytes
    data: bytearray = field(default_factory=bytearray)
    error: str | None = None
    done_ns: int = 0


def _kernel_stamp(ancillary: list) -> int | None:
    for level, kind, payload in ancillary:
        if level == socket.SOL_SOCKET and kind == SO_TIMESTAMPNS:
            sec, nsec = _STAMP.unpack(payload[: _STAMP.size])
            return sec * 1_000_000_000 + nsec
    return None


def _answer(c: _Conn) -> Answer:
    latency = (c.done_ns - c.t0_ns) / 1e9
    arrival = None if c.first_ns is None else max(0, c.first_ns - c.t0_ns) / 1e9
    head = bytes(c.data).split(b"\r\n\r\n", 1)[0].decode("latin-1").split("\r\n")
    if c.error == "timeout" or not head[0].startswith("HTTP/"):
        return Answer(c.error or "no answer", latency, arrival, None)
    headers = dict(line.lower().split(": ", 1) for line in head[1:] if ": " in line)
    return Answer(int(head[0].split()[1]), latency, arrival, headers.get("retry-after"))


def send_burst(
    host: str,
    port: int,
    head: bytes,
    body: bytes,
    n: int,
    expect: bool,
    settle_s: float = 0.0,
    timeout_s: float = 120,
) -> tuple[list[Answer], float]:
    """N copies of one request (`head` ends with its blank line) sent at once.

    settle_s : seconds between opening the last connection and the first write
    timeout_s : the answers still open then end with the status "timeout"
    returns : the answers in request order; the seconds until the last one ended
    """
    sel = selectors.DefaultSelector()
    conns = []
    for _ in range(n):
        s = socket.create_connection((host, port))
        s.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
        s.setblocking(False)
        first = head if expect else head + body
        conns.append(_Conn(s, memoryview(first), body if expect else None))
    time.sleep(settle_s)
    start = time.time_ns()  # the kernel's stamps are CLOCK_REALTIME, as time_ns
    for c in conns:
        c.t0_ns = time.time_ns()
        _write(c)
        sel.register(c.sock, _events(c), c)
    open_, deadline = n, time.monotonic() + timeout_s
    while open_:
        wait = deadline - time.monotonic()
        events = sel.select(wait) if wait > 0 else []
        if not events:
            for key in list(sel.get_map().values()):
                key.data.error, key.data.done_ns = "timeout", time.time_ns()
                key.fileobj.close()
            break
        for key, mask in events:
            c: _Conn = key.data
            if mask & selectors.EVENT_WRITE:
                _write(c)
            if mask & selectors.EVENT_READ and _read(c):
                c.done_ns = time.time_ns()
                sel.unregister(c.sock)
                c.sock.close()
                open_ -= 1
                continue
            sel.modify(c.sock, _events(c), c)
    sel.close()
    return [_answer(c) for c in conns], (time.time_ns() - start) / 1e9


def _events(c: _Conn) -> int:
    return selectors.EVENT_READ | (selectors.EVENT_WRITE if len(c.pending) else 0)


def _write(c: _Conn) -> None:
    try:
        while len(c.pending):
            sent = c.sock.send(c.pending)
            c.pending = c.pending[sent:]
    except BlockingIOError:
        pass
    except OSError:  # refused at its head: the server closed before the body was in
        c.pending = memoryview(b"")


def _read(c: _Conn) -> bool:
    """Read what has arrived; True at the answer's end (EOF or a reset after it)."""
    while True:
        try:
            data, ancillary, _, _ = c.sock.recvmsg(1 << 16, socket.CMSG_SPACE(_STAMP.size))
        except BlockingIOError:
            return False
        except OSError as e:
            c.error = errno.errorcode.get(e.errno, type(e).__name__)
            return True
        if not data:
            return True
        if c.first_ns is None:
            c.first_ns = _kernel_stamp(ancillary)
        c.data += data
        if c.body is not None and b"\r\n\r\n" in c.data:  # the answer to Expect
            if c.data.startswith(b"HTTP/1.1 100"):
                c.data = c.data.split(b"\r\n\r\n", 1)[1]
                c.pending = memoryview(c.body)
                c.first_ns = c.first_ns if c.data else None  # the answer starts later
                _write(c)
            c.body = None
