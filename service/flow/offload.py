"""Running a request's stages off the event loop under its deadline: CPU work in a thread
of the runtime's stage pool (`in_thread`), model work through the batching queue
(`run_jobs`)."""

from __future__ import annotations

import asyncio
import threading
import time
from collections.abc import Awaitable
from concurrent.futures import Executor

from ..admission import Ticket
from ..inference.job_errors import DeadlineExceeded, QueueFull
from ..inference.strand_jobs import StrandJob, StrandOutput
from ..runtime import Runtime


async def in_thread(
    work: Ticket | float,
    fn,
    *args,
    pool: Executor | None = None,
    stage: str | None = None,
):
    """fn(*args) in a thread of `pool`, given up at the deadline.

    work : the request's `Ticket` (its deadline, counted from arrival), or a deadline
        (time.monotonic seconds)
    pool : `Runtime.stages` (one thread per core, so that per-request numpy work cannot
        starve the model workers of the cores); None: the event loop's default executor
    stage : the stage's name in `hairnet_admission_total` (with a ticket)
    raises DeadlineExceeded when the deadline has passed before the stage starts (also
    after waiting for a thread: then it never runs) or passes while it runs. A running
    stage is not stopped: its result is dropped, but it keeps its pool thread (its core)
    and holds the ticket until it ends, so neither the pool nor the admission budget
    is handed to other work while its CPU is still busy (service/pools.py).
    """
    ticket = work if isinstance(work, Ticket) else None
    deadline = ticket.deadline if ticket is not None else float(work)
    if ticket is not None and stage is not None:
        ticket.check(stage)
    elif time.monotonic() >= deadline:
        raise DeadlineExceeded()
    state = {"started": False, "abandoned": False}
    lock = threading.Lock()

    def run():
        with lock:
            if state["abandoned"]:
                return None
            state["started"] = True
        try:
            if time.monotonic() >= deadline:  # waited past it for a thread
                raise DeadlineExceeded()
            if ticket is not None:
                ticket.stage_runs()
            return fn(*args)
        finally:
            if ticket is not None:
                ticket.drop()

    if ticket is not None:
        ticket.hold()
    try:
        async with asyncio.timeout(max(deadline - time.monotonic(), 0.0)):
            # cancelling this future gives up waiting; a running `run` goes on in its thread
            return await asyncio.get_running_loop().run_in_executor(pool, run)
    except (TimeoutError, DeadlineExceeded):
        if ticket is not None and stage is not None:
            ticket.expired(stage)
        raise DeadlineExceeded() from None
    finally:
        with lock:
            never_ran = not state["started"]
            state["abandoned"] = True
        if never_ran and ticket is not None:
            ticket.drop()


async def run_jobs(
    runtime: Runtime, jobs: list[StrandJob], work: Ticket | float
) -> list[StrandOutput]:
    """Send jobs through the batching queue, at most one batch at a time; results in order.

    (Submitting in batch-sized chunks keeps a long sequence from filling the queue alone.)
    work : the request's Ticket (stage `model`), or a deadline
    """
    ticket = work if isinstance(work, Ticket) else None
    deadline = ticket.deadline if ticket is not None else float(work)
    outs: list[StrandOutput] = []
    size = runtime.settings.max_batch
    for start in range(0, len(jobs), size):
        if ticket is not None:
            ticket.check("model")
        try:
            outs += await runtime.batcher.submit_many(jobs[start : start + size], deadline)
        except DeadlineExceeded:
            if ticket is not None:
                ticket.expired("model")
            raise
        except QueueFull:
            if ticket is not None:
                ticket.admission.count("model", "refused")
            raise
    return outs


async def together(*steps: Awaitable) -> list:
    """The results of `steps`, run at once (two stages that do not need each other, on
    different pools). The first failure cancels the others and is raised as itself, as
    one stage's error would be (asyncio.TaskGroup would wrap it in an ExceptionGroup)."""
    tasks = [asyncio.ensure_future(step) for step in steps]
    try:
        return list(await asyncio.gather(*tasks))
    except BaseException:
        for task in tasks:
            task.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)
        raise
