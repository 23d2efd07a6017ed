"""A real uvicorn serving the app in a thread of the test process, with the edge settings
of `python -m service` (service/edge.py)."""

from __future__ import annotations

import socket
import threading
import time

import uvicorn

from service import edge
from service.app import create_app
from service.middleware.stack import edge_admission
from tests.harness import free_port


class Live:
    def __init__(self, settings):
        self.settings = settings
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

    def __enter__(self) -> Live:
        self.thread.start()
        t_end = time.monotonic() + 120
        while not self.server.started:
            assert time.monotonic() < t_end, "uvicorn did not start"
            assert self.thread.is_alive(), "uvicorn exited"
            time.sleep(0.05)
        return self

    def __exit__(self, *exc) -> None:
        self.server.should_exit = True
        self.thread.join(30)

    def connect(self, timeout: float = 10.0) -> socket.socket:
        return socket.create_connection(("127.0.0.1", self.port), timeout=timeout)

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"
