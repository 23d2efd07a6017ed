"""A batching queue in front of the model (after BentoML's dispatcher, minus its quirks).

A `Job` holds its payload, its enqueue time (`time.monotonic`), its deadline and a future.
Consumers (one per model worker thread) take jobs first-in first-out, up to `max_batch`
jobs or until `max_wait` has passed since the first of them was enqueued, and run the
batch in a worker thread, off the event loop. A consumer waits for more jobs only while
every other consumer is busy: with one idle, the next job would start at once anyway, so
a lone request is not held back by `max_wait` (one client, 2 workers: the mean queue
wait fell from the full `max_wait` to a small fraction of it; docs/BENCHMARKS.md, "Figures
moved out of the code"). Every result goes to the future of the job that sent it; an
exception fails every future of that batch (and nothing else). Jobs past their deadline,
or whose caller has gone (cancelled future), are dropped before they cost model time.

The queue is bounded: `submit` raises `QueueFull` at once when it holds `queue_size` jobs,
which the HTTP layer turns into 503 + Retry-After. `close` refuses new jobs and lets the
accepted ones finish (graceful drain).
"""

from __future__ import annotations

import asyncio
import time
from collections import deque
from collections.abc import Callable, Sequence
from concurrent.futures import Executor, ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any, Protocol

from .job_errors import BatchFailed, DeadlineExceeded, QueueFull, ShuttingDown


class Observer(Protocol):
    """What the batcher reports (service.metrics.Metrics implements it)."""

    def queue_depth(self, depth: int) -> None: ...
    def queue_wait(self, seconds: float) -> None: ...
    def batch(self, size: int, seconds: float) -> None: ...
    def dropped(self, reason: str) -> None: ...


class Silent:
    """An `Observer` that ignores every event (subclass it to watch some)."""

    def queue_depth(self, depth: int) -> None: ...
    def queue_wait(self, seconds: float) -> None: ...
    def batch(self, size: int, seconds: float) -> None: ...
    def dropped(self, reason: str) -> None: ...


@dataclass(eq=False)
class Job:
    """payload : what `run_batch` gets; enqueued, deadline : time.monotonic() seconds."""

    payload: Any
    enqueued: float
    deadline: float
    future: asyncio.Future = field(repr=False)


class Batcher:
    """Gathers jobs into batches for `run_batch(payloads) -> results` (same order, length).

    max_batch : most jobs in one call
    max_wait : seconds a batch may wait for more jobs after its first one was enqueued
        (only while every other worker is busy)
    queue_size : most jobs waiting; beyond it `submit` raises QueueFull
    workers : batches in flight at once (threads)
    executor : runs the batches, `workers` threads, owned by the caller (the service's
        `Pools.model`); None: the batcher makes its own and shuts it down at `close`
    """

    def __init__(
        self,
        run_batch: Callable[[list[Any]], Sequence[Any]],
        *,
        max_batch: int = 8,
        max_wait: float = 0.005,
        queue_size: int = 64,
        workers: int = 1,
        observer: Observer | None = None,
        executor: Executor | None = None,
    ):
        if max_batch < 1 or queue_size < 1 or workers < 1 or max_wait < 0:
            raise ValueError("max_batch, queue_size and workers must be ≥ 1, max_wait ≥ 0")
        self.run_batch = run_batch
        self.max_batch, self.max_wait = max_batch, max_wait
        self.queue_size, self.workers = queue_size, workers
        self.observer: Observer = observer or Silent()
        self._pending: deque[Job] = deque()
        self._arrived: asyncio.Event | None = None
        self._consumers: list[asyncio.Task] = []
        self._given = executor
        self._executor: Executor | None = executor
        self._closing = False
        self._busy = 0  # consumers holding jobs (gathering a batch or running it)
        self._idle: asyncio.Event | None = None

    # ------------------------------------------------------------------ lifecycle
    async def start(self) -> None:
        """Start the consumers (call from the event loop that will submit)."""
        self._arrived = asyncio.Event()
        self._idle = asyncio.Event()
        self._idle.set()
        if self._given is None:
            self._executor = ThreadPoolExecutor(self.workers, thread_name_prefix="hairnet-model")
        self._consumers = [
            asyncio.create_task(self._consume(), name=f"hairnet-batcher-{k}")
            for k in range(self.workers)
        ]

    async def close(self, timeout: float = 30.0) -> None:
        """Refuse new jobs, let queued and running ones finish (up to `timeout` s), stop."""
        self._closing = True
        if self._idle is not None:
            try:
                await asyncio.wait_for(self._idle.wait(), timeout)
            except TimeoutError:
                pass
        for job in list(self._pending):
            if not job.future.done():
                job.future.set_exception(ShuttingDown())
        self._pending.clear()
        for task in self._consumers:
            task.cancel()
        await asyncio.gather(*self._consumers, return_exceptions=True)
        self._consumers = []
        if self._executor is not None and self._given is None:
            self._executor.shutdown(wait=True)
            self._executor = None

    @property
    def depth(self) -> int:
        """Jobs waiting (not yet in a batch)."""
        return len(self._pending)

    # ------------------------------------------------------------------ submitting
    def enqueue(self, payloads: Sequence[Any], deadline: float) -> list[asyncio.Future]:
        """Queue payloads as one unit (all or none); returns their futures.

        deadline : time.monotonic() seconds after which the jobs are worthless
        raises QueueFull when they do not all fit, ShuttingDown while draining
        """
        if self._closing or self._arrived is None:
            raise ShuttingDown()
        if len(self._pending) + len(payloads) > self.queue_size:
            self.observer.dropped("queue_full")
            raise QueueFull()
        loop = asyncio.get_running_loop()
        now = time.monotonic()
        futures = []
        for payload in payloads:
            fut = loop.create_future()
            self._pending.append(Job(payload, now, deadline, fut))
            futures.append(fut)
        self._idle.clear()
        self.observer.queue_depth(len(self._pending))
        self._arrived.set()
        return futures

    async def submit(self, payload: Any, deadline: float) -> Any:
        """Queue one payload and wait for its result (or DeadlineExceeded at `deadline`)."""
        return (await self.submit_many([payload], deadline))[0]

    async def submit_many(self, payloads: Sequence[Any], deadline: float) -> list[Any]:
        """Queue payloads together and wait for all their results."""
        futures = self.enqueue(payloads, deadline)
        remaining = deadline - time.monotonic()
        try:
            async with asyncio.timeout(max(remaining, 0.0)):
                return list(await asyncio.gather(*futures))
        except TimeoutError:
            raise DeadlineExceeded() from None
        finally:
            for fut in futures:  # a caller that left (timeout, disconnect): drop its jobs
                if not fut.done():
                    fut.cancel()

    # ------------------------------------------------------------------ consuming
    async def _take(self) -> Job:
        while not self._pending:
            self._arrived.clear()
            await self._arrived.wait()
        return self._pending.popleft()

    async def _consume(self) -> None:
        loop = asyncio.get_running_loop()
        while True:
            first = await self._take()
            self._busy += 1  # from here until its batch is done: close() waits for it
            try:
                batch = await self._gather(first)
                self.observer.queue_depth(len(self._pending))
                await self._run(loop, batch)
            finally:
                self._busy -= 1
                if not self._pending and self._busy == 0:
                    self._idle.set()

    async def _gather(self, first: Job) -> list[Job]:
        """`first` and the jobs that join it: up to max_batch, within max_wait of its
        arrival, and only while no other consumer is idle."""
        batch = [first]
        wait_until = first.enqueued + self.max_wait
        while len(batch) < self.max_batch:
            if self._pending:
                batch.append(self._pending.popleft())
                continue
            if self._busy < self.workers:  # an idle one takes the next job at once
                break
            remaining = wait_until - time.monotonic()
            if remaining <= 0:
                break
            self._arrived.clear()
            try:
                await asyncio.wait_for(self._arrived.wait(), remaining)
            except TimeoutError:
                break
        return batch

    async def _run(self, loop: asyncio.AbstractEventLoop, batch: list[Job]) -> None:
        now = time.monotonic()
        live = []
        for job in batch:
            if job.future.done():  # caller gone
                self.observer.dropped("cancelled")
            elif now > job.deadline:
                self.observer.dropped("deadline")
                job.future.set_exception(DeadlineExceeded())
            else:
                self.observer.queue_wait(now - job.enqueued)
                live.append(job)
        if not live:
            return
        t0 = time.perf_counter()
        try:
            results = await loop.run_in_executor(
                self._executor, self.run_batch, [j.payload for j in live]
            )
            if len(results) != len(live):
                raise RuntimeError(f"run_batch returned {len(results)} results for {len(live)}")
        except Exception as e:  # one failure fails the whole batch, nothing else
            self.observer.batch(len(live), time.perf_counter() - t0)
            for job in live:
                if not job.future.done():
                    job.future.set_exception(BatchFailed(str(e) or type(e).__name__))
            return
        self.observer.batch(len(live), time.perf_counter() - t0)
        for job, result in zip(live, results, strict=True):
            if not job.future.done():
                job.future.set_result(result)
