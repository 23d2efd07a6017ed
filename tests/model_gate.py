"""A stand-in for the batcher's model call that tests order their events on.

The batching and backpressure tests need to know when a batch is in the model, to keep
it there while they queue more work behind it, and to make a batch fail: events, not
sleeps, so that a slow machine cannot reorder them.
"""

from __future__ import annotations

import threading
from collections.abc import Callable


class ModelGate:
    """run_batch(payloads) → inner(payloads), watched and held.

    Records each batch (`batches`, in the order they ran, and the `threads` that ran them);
    built with hold=True, every batch waits in the model until `release` is set; raises
    RuntimeError when fail_when(payloads). `entered` is set once a batch is in the model,
    `ran` once one has left it.
    """

    def __init__(
        self,
        inner: Callable[[list], list],
        hold: bool = False,
        fail_when: Callable[[list], bool] | None = None,
    ):
        self.inner, self.fail_when = inner, fail_when
        self.batches: list[list] = []
        self.threads: set[str] = set()
        self.entered, self.ran, self.release = (threading.Event() for _ in range(3))
        if not hold:
            self.release.set()

    @classmethod
    def around(cls, runtime, **kwargs) -> ModelGate:
        """Put a gate around a running service's model (`runtime.batcher.run_batch`)."""
        gate = cls(runtime.batcher.run_batch, **kwargs)
        runtime.batcher.run_batch = gate
        return gate

    @property
    def sizes(self) -> list[int]:
        return [len(b) for b in self.batches]

    def __call__(self, payloads: list) -> list:
        self.threads.add(threading.current_thread().name)
        self.batches.append(list(payloads))
        self.entered.set()
        try:
            assert self.release.wait(30), "the test never released the model"
            if self.fail_when is not None and self.fail_when(payloads):
                raise RuntimeError("injected model failure")
            return self.inner(payloads)
        finally:
            self.ran.set()
