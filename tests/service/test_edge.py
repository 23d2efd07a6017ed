"""Issue 14, the edge: header limits and timeout (service/edge.py), 413 closing the
connection and chunked uploads cut as they stream, admission before the body is read,
and the deadline counted from arrival. Against a real uvicorn in a thread of this process
(tests.harness.InProcessServer: the protocol guard lives below ASGI, where TestClient does
not reach)."""

from __future__ import annotations

import socket
import time

import pytest

from tests.harness import InProcessServer, wait_until


def read_answer(sock: socket.socket) -> bytes:
    """Everything the server sends until it closes the connection (or 10 s pass)."""
    out = b""
    try:
        while chunk := sock.recv(65536):
            out += chunk
    except (TimeoutError, ConnectionResetError):
        pass
    return out


def read_until_closed(sock: socket.socket, wait: float) -> bytes | None:
    """What the server sends before it closes the connection; None when the connection is
    still open, silent for `wait` s."""
    sock.settimeout(wait)
    out = b""
    try:
        while chunk := sock.recv(65536):
            out += chunk
    except ConnectionResetError:
        pass
    except TimeoutError:
        return None
    return out


@pytest.fixture(scope="module")
def live(make_settings):
    settings = make_settings(
        max_header_bytes=8192,
        max_headers=20,
        header_timeout_s=1.0,
        keep_alive_s=60,  # past every read wait here: only the header timer closes early
        max_body_bytes=65536,
    )
    with InProcessServer(settings) as server:
        yield server


def test_header_too_large_is_431_and_closed(live):
    with live.connect() as s:
        s.sendall(b"GET /healthz HTTP/1.1\r\nHost: x\r\nX-Big: " + b"a" * 20000)
        answer = read_answer(s)
    assert answer.startswith(b"HTTP/1.1 431"), answer[:200]
    assert b"connection: close" in answer
    assert b"header_too_large" in answer


def test_header_just_under_the_limit_is_served(live):
    with live.connect() as s:
        s.sendall(b"GET /healthz HTTP/1.1\r\nHost: x\r\nX-Big: " + b"a" * 7000 + b"\r\n\r\n")
        s.settimeout(10)
        assert s.recv(65536).startswith(b"HTTP/1.1 200")


def test_too_many_headers_is_431(live):
    fields = b"".join(b"X-H%d: v\r\n" % i for i in range(30))
    with live.connect() as s:
        s.sendall(b"GET /healthz HTTP/1.1\r\nHost: x\r\n" + fields + b"\r\n")
        answer = read_answer(s)
    assert answer.startswith(b"HTTP/1.1 431"), answer[:200]
    assert b"too_many_headers" in answer


def test_slow_head_is_cut_at_the_header_timeout(live):
    """Heads that never end are answered 408 header_timeout and closed; a connection that
    sends nothing is closed without a word. The keep-alive timer (60 s) is past the 10 s
    read wait, so the header timer (1 s) is what closed them; the time it took is printed,
    not asserted."""
    socks = []
    t0 = time.monotonic()
    for _ in range(5):  # slowloris: heads that never end
        s = live.connect()
        s.sendall(b"GET /healthz HTTP/1.1\r\nHost: x\r\n")
        socks.append(s)
    idle = live.connect()  # and one that sends nothing at all
    socks.append(idle)
    try:
        answers = [read_until_closed(s, wait=10.0) for s in socks]
    finally:
        for s in socks:
            s.close()
    print(f"6 slow connections closed within {time.monotonic() - t0:.2f} s (header timeout 1 s)")
    *heads, silent = answers
    for answer in heads:
        assert answer is not None, "a slow head was never cut"
        assert answer.startswith(b"HTTP/1.1 408"), answer[:200]
        assert b"connection: close" in answer
        assert b'"header_timeout"' in answer and b"did not arrive within 1 s" in answer
    assert silent == b"", silent  # closed, and nothing said to a client that said nothing
    with live.connect() as s:  # the server still answers
        s.sendall(b"GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n")
        s.settimeout(10)
        assert s.recv(65536).startswith(b"HTTP/1.1 200")


def test_413_closes_the_connection_and_reads_no_more(live):
    with live.connect() as s:
        s.sendall(
            b"POST /reconstruct HTTP/1.1\r\nHost: x\r\n"
            b"Content-Type: multipart/form-data; boundary=b\r\n"
            b"Content-Length: 50000000\r\n\r\n" + b"\x00" * 1000
        )
        answer = read_answer(s)
    assert answer.startswith(b"HTTP/1.1 413"), answer[:200]
    assert b"connection: close" in answer.lower()


def test_chunked_upload_is_cut_as_it_streams(live):
    with live.connect() as s:
        s.sendall(
            b"POST /reconstruct HTTP/1.1\r\nHost: x\r\n"
            b"Content-Type: multipart/form-data; boundary=b\r\n"
            b"Transfer-Encoding: chunked\r\n\r\n"
        )
        part = b'--b\r\nContent-Disposition: form-data; name="image"; filename="a"\r\n\r\n'
        s.sendall(b"%x\r\n%s\r\n" % (len(part), part))
        sent, refused = 0, False
        chunk = b"\x00" * 16384
        s.settimeout(0.05)
        while sent < 50_000_000:  # the client would send 50 MB; the limit is 64 kB
            try:
                s.sendall(b"%x\r\n%s\r\n" % (len(chunk), chunk))
                sent += len(chunk)
            except (BrokenPipeError, ConnectionResetError, TimeoutError):
                refused = True
                break
            try:
                if s.recv(1, socket.MSG_PEEK):
                    refused = True
                    break
            except TimeoutError:
                pass
        assert refused
        assert sent < 5_000_000, sent  # cut near the limit, not after the whole upload
        s.settimeout(10)
        answer = read_answer(s)
    assert answer.startswith(b"HTTP/1.1 413"), answer[:200]
    assert b"connection: close" in answer.lower()


def test_refused_before_the_body_is_read(make_settings, orientation_png):
    """With the budget full, a request is answered 503 on its headers alone (the body it
    announces never comes: any answer at all is one given before reading it)."""
    settings = make_settings(max_in_flight=1, request_timeout_s=20)
    with InProcessServer(settings) as server:
        admission = server.app.state.runtime.admission
        ticket = admission.admit()  # the one slot, taken
        try:
            with server.connect() as s:
                s.sendall(
                    b"POST /reconstruct HTTP/1.1\r\nHost: x\r\n"
                    b"Content-Type: multipart/form-data; boundary=b\r\n"
                    b"Content-Length: 1000000\r\n\r\n"  # and no body at all
                )
                answer = read_answer(s)
            assert answer.startswith(b"HTTP/1.1 503"), answer[:300]
            assert b"retry-after: " in answer.lower()
            assert b"overloaded" in answer
        finally:
            ticket.drop()


def test_admitted_at_the_head_and_given_back_when_the_client_leaves(make_settings):
    """The edge takes the ticket as soon as the head is parsed (before the app runs); a
    second request finds the budget full; the first leaving without its body frees it."""
    settings = make_settings(max_in_flight=1, request_timeout_s=20)
    head = (
        b"POST /reconstruct HTTP/1.1\r\nHost: x\r\n"
        b"Content-Type: multipart/form-data; boundary=b\r\nContent-Length: 1000\r\n\r\n"
    )
    with InProcessServer(settings) as server:
        admission = server.app.state.runtime.admission
        first = server.connect()
        first.sendall(head)  # admitted, then waits for a body that never comes
        wait_until(lambda: admission.active == 1, 5, "the first request admitted")
        with server.connect() as s:
            s.sendall(head)
            answer = read_answer(s)
        assert answer.startswith(b"HTTP/1.1 503"), answer[:300]
        assert b"connection: close" in answer and b"x-model-version: " in answer
        first.close()
        wait_until(lambda: admission.active == 0, 5, "the ticket given back")
        metrics = server.app.state.metrics.render().decode()
        assert 'hairnet_admission_total{result="refused",stage="arrival"} 1.0' in metrics
        assert 'hairnet_requests_total{endpoint="/reconstruct",status="503"} 1.0' in metrics


def test_deadline_counts_from_arrival(make_settings, orientation_png):
    """A slow upload uses up its deadline: cut when the body is in (504), not served late."""
    settings = make_settings(request_timeout_s=1.0)
    with InProcessServer(settings) as server:
        head = (
            b"POST /reconstruct HTTP/1.1\r\nHost: x\r\n"
            b"Content-Type: multipart/form-data; boundary=b\r\n"
        )
        body = (
            b'--b\r\nContent-Disposition: form-data; name="input"\r\n\r\norientation\r\n'
            b'--b\r\nContent-Disposition: form-data; name="image"; filename="o.png"\r\n'
            b"Content-Type: image/png\r\n\r\n" + orientation_png + b"\r\n--b--\r\n"
        )
        with server.connect() as s:
            s.sendall(head + b"Content-Length: %d\r\n\r\n" % len(body))
            half = len(body) // 2
            s.sendall(body[:half])
            time.sleep(1.3)  # the behaviour under test: a slow upload outlives its deadline
            s.sendall(body[half:])
            answer = read_answer_once(s)
        assert answer.startswith(b"HTTP/1.1 504"), answer[:300]  # cut, not served late
        assert b"deadline_exceeded" in answer
        metrics = server.app.state.metrics.render().decode()
        assert 'hairnet_admission_total{result="expired",stage="read"} 1.0' in metrics


def read_answer_once(sock: socket.socket) -> bytes:
    sock.settimeout(15)
    data = sock.recv(65536)
    return data


def test_app_starts_run_one_per_loop_turn_in_order():
    """`edge.TurnStarts`: of three starts given at once, one runs per turn and what was
    scheduled meanwhile runs between them; a start that raises does not stall the rest."""
    import asyncio

    from service.edge import TurnStarts

    log: list[str] = []

    def boom() -> None:
        log.append("b")
        raise RuntimeError("b fails")

    async def main() -> None:
        loop = asyncio.get_running_loop()
        loop.set_exception_handler(lambda loop, ctx: log.append("handled"))
        starts = TurnStarts(loop)
        for start in (lambda: log.append("a"), boom, lambda: log.append("c")):
            starts.add(start)
        loop.call_soon(lambda: log.append("next turn's work"))
        for _ in range(5):
            await asyncio.sleep(0)

    asyncio.run(main())
    assert log == ["a", "next turn's work", "b", "handled", "c"]


def test_admitted_starts_wait_for_a_place_and_plain_ones_do_not():
    """`TurnStarts.add_gated`: with one place, the second admitted start waits until the
    first gives it back (once, however often it says so); a plain start passes both."""
    import asyncio

    from service.edge import TurnStarts

    log: list[str] = []
    places: list = []

    def gated(name: str):
        def start(release) -> None:
            log.append(name)
            places.append(release)

        return start

    async def turns(n: int = 4) -> None:
        for _ in range(n):
            await asyncio.sleep(0)

    async def main() -> None:
        starts = TurnStarts(asyncio.get_running_loop(), max_starting=1)
        starts.add_gated(gated("g1"))
        starts.add_gated(gated("g2"))
        starts.add_gated(gated("g3"))
        starts.add(lambda: log.append("healthz"))
        await turns()
        assert log == ["healthz", "g1"]  # given last, started first
        places[0]()
        places[0]()  # said twice: still one place
        await turns()
        assert log == ["healthz", "g1", "g2"]
        places[1]()
        await turns()
        assert log == ["healthz", "g1", "g2", "g3"]

    asyncio.run(main())


def test_a_slow_upload_gives_its_start_place_to_the_next(
    make_settings, orientation_png, monkeypatch
):
    """Admitted apps start as places free (2 × cores, one core here: two places). Two
    uploads that stall mid-body wait on the network, not for a thread: they give their
    places up, and a third request, sent whole, is served while they still wait."""
    import service.edge as edge

    monkeypatch.setattr(edge, "cpu_cores", lambda: 1)
    settings = make_settings(max_in_flight=8, request_timeout_s=30)
    body = (
        b'--b\r\nContent-Disposition: form-data; name="input"\r\n\r\norientation\r\n'
        b'--b\r\nContent-Disposition: form-data; name="image"; filename="o.png"\r\n'
        b"Content-Type: image/png\r\n\r\n" + orientation_png + b"\r\n--b--\r\n"
    )
    head = (
        b"POST /reconstruct HTTP/1.1\r\nHost: x\r\n"
        b"Content-Type: multipart/form-data; boundary=b\r\n"
        b"Content-Length: %d\r\n\r\n" % len(body)
    )
    with InProcessServer(settings) as server:
        admission = server.app.state.runtime.admission
        slow = [server.connect(), server.connect()]
        try:
            for s in slow:
                s.sendall(head + body[:100])  # and the rest never comes
            wait_until(lambda: admission.active == 2, 5, "both slow uploads admitted")
            with server.connect() as s:
                s.sendall(head + body)
                answer = read_answer(s)
            assert answer.startswith(b"HTTP/1.1 200"), answer[:300]
            assert admission.active == 2  # the slow ones still wait for their bodies
        finally:
            for s in slow:
                s.close()
