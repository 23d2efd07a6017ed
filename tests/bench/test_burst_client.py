"""bench.burst_client: every request sent, every answer read and timed, Expect honoured."""

from __future__ import annotations

import asyncio
import threading

import pytest

from bench.burst_client import send_burst
from bench.throughput import refusing_server

BODY = b"x" * 300_000  # more than a socket takes in one send


class _EchoLength(asyncio.Protocol):
    """Answers 200 with the body's length once it is all in; with Expect: 100-continue the
    go-ahead comes first, and a body sent before it is refused with 417."""

    def connection_made(self, transport: asyncio.Transport) -> None:
        self.transport, self.buffer, self.need = transport, b"", None

    def data_received(self, data: bytes) -> None:
        self.buffer += data
        if self.need is None and b"\r\n\r\n" in self.buffer:
            head, self.buffer = self.buffer.split(b"\r\n\r\n", 1)
            lines = head.decode().lower().split("\r\n")
            self.need = int(next(x for x in lines if x.startswith("content-length")).split(":")[1])
            if "expect: 100-continue" in lines:
                if self.buffer:  # the body must wait for the go-ahead
                    return self._answer(b"417 Expectation Failed", b"early")
                self.transport.write(b"HTTP/1.1 100 Continue\r\n\r\n")
        if self.need is not None and len(self.buffer) >= self.need:
            self._answer(b"200 OK", str(len(self.buffer)).encode())

    def _answer(self, status: bytes, body: bytes) -> None:
        self.transport.write(
            b"HTTP/1.1 %s\r\ncontent-length: %d\r\nconnection: close\r\n\r\n%s"
            % (status, len(body), body)
        )
        self.transport.close()
        self.need = -1


@pytest.fixture
def echo_port():
    loop = asyncio.new_event_loop()
    server = loop.run_until_complete(loop.create_server(_EchoLength, "127.0.0.1", 0))
    thread = threading.Thread(target=loop.run_forever, daemon=True)
    thread.start()
    yield server.sockets[0].getsockname()[1]
    loop.call_soon_threadsafe(loop.stop)
    thread.join(5)


def _head(expect: bool) -> bytes:
    extra = b"Expect: 100-continue\r\n" if expect else b""
    return b"POST / HTTP/1.1\r\nHost: x\r\nContent-Length: %d\r\n%s\r\n" % (len(BODY), extra)


@pytest.mark.parametrize("expect", [True, False])
def test_every_body_arrives_and_every_answer_is_timed(echo_port, expect):
    answers, wall = send_burst("127.0.0.1", echo_port, _head(expect), BODY, 20, expect)
    assert [a.status for a in answers] == [200] * 20
    for a in answers:
        assert a.arrival_s is not None and 0 <= a.arrival_s <= a.latency_s <= wall


def test_refusals_at_the_head_are_read_with_their_retry_after():
    with refusing_server() as url:
        port = int(url.rsplit(":", 1)[1])
        answers, _ = send_burst("127.0.0.1", port, _head(False), BODY, 30, expect=False)
    assert {a.status for a in answers} == {503}
    assert all(a.retry_after == "1" for a in answers)


def test_an_answer_that_never_comes_ends_at_the_timeout(echo_port):
    short = b"POST / HTTP/1.1\r\nHost: x\r\nContent-Length: %d\r\n\r\n" % (len(BODY) + 1)
    answers, wall = send_burst("127.0.0.1", echo_port, short, BODY, 3, False, timeout_s=0.5)
    assert [a.status for a in answers] == ["timeout"] * 3
    assert 0.5 <= wall < 5
