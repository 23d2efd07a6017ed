"""Every thread pool of the running service: `Runtime.start` makes them, sized from the
settings and the cores, and `Runtime.stop` closes them (docs/ARCHITECTURE.md, Concurrency).

- `stages`, one thread per core: a request's CPU stages (`flow.offload.in_thread`:
  preprocessing, reconstruction and export, serialisation);
- `model`, `HAIRNET_WORKERS` threads: the batcher's batches (`inference.batching.Batcher`);
- `refine`, one thread per core (none on one core): the slices of one large
  reconstruction (`reconstruct.refine`).

A pool's thread is not given back before its function returns: a stage whose request was
cut at its deadline (504) or left (client gone) keeps its thread, and so its core, until
it really ends, and a stage still queued when its request gives up never runs. So at most
one stage per core runs at any time, whatever was cancelled.
"""

from __future__ import annotations

import asyncio
import logging
import os
import threading
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from functools import partial

from .cores import cpu_cores
from .settings import Settings

log = logging.getLogger("hairnet.service")


def _lower_priority(nice: int) -> None:
    """Run the calling pool thread `nice` steps below the event loop (Linux: a thread's
    own priority), so the loop that admits, refuses and answers /healthz gets a core
    when the stages fill them all."""
    if nice > 0 and hasattr(os, "setpriority"):
        tid = threading.get_native_id()
        try:
            os.setpriority(os.PRIO_PROCESS, tid, os.getpriority(os.PRIO_PROCESS, tid) + nice)
        except OSError as exc:  # a sandbox may refuse it; the pool still works
            log.warning("pool thread priority not lowered: %s", exc)


@dataclass
class Pools:
    """stages, model, refine : the executors (module doc); refine_threads : the most
    slices one reconstruction is cut into (1: none, `refine` is None)."""

    stages: ThreadPoolExecutor
    model: ThreadPoolExecutor
    refine: ThreadPoolExecutor | None
    refine_threads: int

    @classmethod
    def start(cls, settings: Settings, cores: int | None = None) -> Pools:
        """The pools for `settings` on `cores` cores (default: those this process may use)."""
        cores = cpu_cores() if cores is None else max(1, cores)

        def pool(threads: int, name: str) -> ThreadPoolExecutor:
            return ThreadPoolExecutor(
                threads, f"hairnet-{name}", _lower_priority, (settings.stage_nice,)
            )

        return cls(
            stages=pool(cores, "stage"),
            model=pool(settings.workers, "model"),
            refine=pool(cores, "refine") if cores > 1 else None,
            refine_threads=cores,
        )

    async def run(self, fn, *args, **kwargs):
        """`fn(*args, **kwargs)` on a stage thread: what loads or first runs the models
        runs here, so the threads onnxruntime and OpenCV start for them inherit the
        pools' lower priority (a thread takes its creator's); started from the loop's
        default threads they ran level with the loop (docs/BENCHMARKS.md, the bursts)."""
        loop = asyncio.get_running_loop()
        return await loop.run_in_executor(self.stages, partial(fn, *args, **kwargs))

    @property
    def executors(self) -> list[ThreadPoolExecutor]:
        return [p for p in (self.stages, self.model, self.refine) if p is not None]

    async def close(self, timeout: float) -> None:
        """Take no more work, drop what is queued, and wait up to `timeout` s for the
        running functions to end (their threads then exit; a stuck one is logged)."""
        for pool in self.executors:
            pool.shutdown(wait=False, cancel_futures=True)
        if timeout <= 0:
            return

        def join() -> None:
            for pool in self.executors:
                pool.shutdown(wait=True)

        try:
            await asyncio.wait_for(asyncio.to_thread(join), timeout)
        except TimeoutError:
            log.warning("worker threads still running %.0f s after shutdown", timeout)
