"""The one server harness of the tests and the benchmarks, with two entry points; each
serves the app on a free port of 127.0.0.1 (`url`, `connect()` for raw sockets) and is a
context manager that stops it.

`Server`: the service as a process (`python -m service`, or the `module` given, e.g. the
load suite's fault-injecting tests.load.serve), ready when /readyz answers 200; its log,
its metrics, its exit code, its pid (the benchmarks read its CPU time and memory). For
what only a process shows: startup and exit, signals and drain, the real settings from
the environment. An env value of None removes that variable.

    with Server({"HAIRNET_MODEL_DIR": "..."}).start() as srv:
        srv.wait_ready()
        httpx.get(srv.url + "/v1/model")

`InProcessServer`: a real uvicorn with the edge settings of `python -m service`
(service/edge.py) serving `create_app(settings)` in a thread of the test process, ready
when uvicorn has started. For what TestClient does not reach (the protocol guard below
ASGI: header limits, slow heads, admission at the head) while the test still reaches the
app's state (`srv.app.state.runtime.admission`, its metrics) and can monkeypatch it.

    with InProcessServer(settings) as srv:
        srv.connect().sendall(b"GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n")
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import httpx

ROOT = Path(__file__).resolve().parents[1]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_until(condition: Callable[[], object], timeout: float, what: str) -> None:
    """Poll `condition` until it is true; fail (AssertionError) after `timeout` seconds."""
    t_end = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < t_end, f"{what}: not reached within {timeout} s"
        time.sleep(0.01)


def metric(text: str, name: str, **labels: str) -> float | None:
    """The value of sample `name` with these labels in a Prometheus text page, else None."""
    from prometheus_client.parser import text_string_to_metric_families

    for family in text_string_to_metric_families(text):
        for sample in family.samples:
            if sample.name == name and all(sample.labels.get(k) == v for k, v in labels.items()):
                return sample.value
    return None


class LocalPort:
    """What both servers share: the app on 127.0.0.1:`port` (set by the subclass)."""

    port: int

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def connect(self, timeout: float = 10.0) -> socket.socket:
        """A raw TCP connection to the server."""
        return socket.create_connection(("127.0.0.1", self.port), timeout=timeout)


@dataclass
class Server(LocalPort):
    """A service process. `url` is http://127.0.0.1:PORT."""

    env: dict[str, str | None] = field(default_factory=dict)
    module: str = "service"
    port: int = field(default_factory=free_port)
    proc: subprocess.Popen | None = None
    log_path: Path | None = None

    @property
    def pid(self) -> int:
        return self.proc.pid

    def start(self, log_path: Path | None = None) -> Server:
        """Start the process, its output in `log_path` (default: a temporary file)."""
        env = {**os.environ, "HAIRNET_HOST": "127.0.0.1", "HAIRNET_PORT": str(self.port)}
        env = {k: v for k, v in (env | self.env).items() if v is not None}
        if log_path is None:
            fd, name = tempfile.mkstemp(prefix="hairnet-service-", suffix=".log")
            os.close(fd)
            log_path, self._owned = Path(name), True
        else:
            self._owned = False
        self.log_path = log_path
        self._log = open(log_path, "wb")  # noqa: SIM115 - closed in stop()
        self._final = None
        self.proc = subprocess.Popen(
            [sys.executable, "-m", self.module],
            cwd=ROOT,
            env=env,
            stdout=self._log,
            stderr=subprocess.STDOUT,
        )
        return self

    def wait_ready(self, timeout: float = 120.0) -> None:
        """Poll /readyz until 200; raise with the log when the process exits (RuntimeError)
        or `timeout` passes (TimeoutError)."""
        t_end = time.monotonic() + timeout
        while time.monotonic() < t_end:
            if self.proc.poll() is not None:
                raise RuntimeError(f"service exited with {self.proc.returncode}:\n{self.log(3000)}")
            try:
                if httpx.get(self.url + "/readyz", timeout=1.0).status_code == 200:
                    return
            except httpx.HTTPError:
                pass
            time.sleep(0.05)
        raise TimeoutError(f"service not ready after {timeout} s:\n{self.log(3000)}")

    def metric(self, name: str, **labels: str) -> float | None:
        """One sample of GET /metrics, parsed (None when absent)."""
        return metric(httpx.get(self.url + "/metrics", timeout=5).text, name, **labels)

    def log(self, tail: int | None = None) -> str:
        """The process's output (its last `tail` characters)."""
        if self._final is None:
            if not self._log.closed:
                self._log.flush()
            text = self.log_path.read_text(errors="replace")
        else:
            text = self._final
        return text[-tail:] if tail else text

    def stop(self, timeout: float = 30.0) -> int:
        """SIGTERM, wait; SIGKILL if it hangs. Returns the exit code."""
        if self.proc is None:
            return 0
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
        if not self._log.closed:
            self._log.close()
            if self._owned:
                self._final = self.log_path.read_text(errors="replace")
                self.log_path.unlink(missing_ok=True)
        return self.proc.returncode

    def __enter__(self) -> Server:
        return self

    def __exit__(self, *exc) -> None:
        self.stop()


class InProcessServer(LocalPort):
    """uvicorn serving `create_app(settings)` in a daemon thread of this process, with the
    edge options of `python -m service`; `app` is the app it serves."""

    def __init__(self, settings, start_timeout: float = 120.0):
        import uvicorn

        from service import edge
        from service.app import create_app
        from service.middleware.stack import edge_admission

        self.settings = settings
        self.start_timeout = start_timeout
        self.port = free_port()
        self.app = create_app(settings)
        config = uvicorn.Config(
            self.app,
            host="127.0.0.1",
            port=self.port,
            log_level="warning",
            access_log=False,
            **edge.uvicorn_options(settings, edge_admission(self.app)),
        )
        self.server = uvicorn.Server(config)
        self.thread = threading.Thread(target=self.server.run, daemon=True)

    def __enter__(self) -> InProcessServer:
        self.thread.start()

        def started() -> bool:
            assert self.thread.is_alive(), "uvicorn exited before it started"
            return self.server.started

        wait_until(started, self.start_timeout, "uvicorn started")
        return self

    def __exit__(self, *exc) -> None:
        self.server.should_exit = True
        self.thread.join(30)
