"""A stage thread keeps its slot until it really ends (service/pools.py, flow/offload.py).

A request cut at its deadline (504) or cancelled (client gone) while its stage runs does
not hand that stage's thread, nor its admission budget, to other work before the stage's
function has returned; a stage still queued when its request gives up never runs.
"""

from __future__ import annotations

import asyncio
import threading
import time
from concurrent.futures import ThreadPoolExecutor

import pytest

from service.admission import Admission
from service.flow.offload import in_thread
from service.inference.job_errors import DeadlineExceeded
from service.pools import Pools

NOT_STARTED_WAIT_S = 0.2  # how long B is watched for not starting


def _blocker(release: threading.Event, started: threading.Event, log: list[str]):
    def job():
        started.set()
        assert release.wait(30)
        log.append("a ends")

    return job


@pytest.mark.parametrize("how", ["expired", "cancelled"])
def test_a_given_up_stage_keeps_its_thread_and_budget(how):
    release, a_started, b_started = threading.Event(), threading.Event(), threading.Event()
    log: list[str] = []
    admission = Admission(capacity=4, timeout_s=0.3 if how == "expired" else 30, retry_after_s=1)

    def job_b():
        b_started.set()
        log.append("b starts")
        return "b"

    async def main():
        with ThreadPoolExecutor(1) as pool:  # one core
            ticket = admission.admit()
            a = asyncio.ensure_future(
                in_thread(ticket, _blocker(release, a_started, log), pool=pool, stage="model")
            )
            await asyncio.to_thread(a_started.wait, 30)
            if how == "cancelled":
                a.cancel()
                with pytest.raises(asyncio.CancelledError):
                    await a
            else:
                with pytest.raises(DeadlineExceeded):
                    await a  # 504 at the ticket's deadline, the job still blocked
            ticket.drop()  # the request's own reference goes, as the middleware does
            assert not release.is_set() and admission.active == 1  # the stage holds it

            b = asyncio.ensure_future(in_thread(time.monotonic() + 30, job_b, pool=pool))
            started = await asyncio.to_thread(b_started.wait, NOT_STARTED_WAIT_S)
            assert not started, "the given-up stage's thread went to another job"
            release.set()
            assert await b == "b"
        assert log == ["a ends", "b starts"]
        assert admission.active == 0  # given back once the stage really ended

    asyncio.run(main())


def test_a_stage_still_queued_when_its_request_gives_up_never_runs():
    release, a_started = threading.Event(), threading.Event()
    log: list[str] = []
    admission = Admission(capacity=4, timeout_s=0.2, retry_after_s=1)

    async def main():
        with ThreadPoolExecutor(1) as pool:
            a = asyncio.ensure_future(
                in_thread(time.monotonic() + 30, _blocker(release, a_started, log), pool=pool)
            )
            await asyncio.to_thread(a_started.wait, 30)
            ticket = admission.admit()
            with pytest.raises(DeadlineExceeded):  # waits for the thread past its deadline
                await in_thread(ticket, log.append, "b runs", pool=pool, stage="reconstruct")
            ticket.drop()
            assert admission.active == 0  # nothing of it runs: its budget is back at once
            release.set()
            await a
        assert log == ["a ends"]

    asyncio.run(main())


def test_pools_are_sized_from_the_settings_and_closed(make_settings):
    settings = make_settings(workers=3)

    async def main():
        one, two = Pools.start(settings, cores=1), Pools.start(settings, cores=2)
        assert one.refine is None and one.refine_threads == 1
        assert two.stages._max_workers == 2 and two.refine._max_workers == 2
        assert two.model._max_workers == 3
        for pools in (one, two):
            await pools.close(timeout=10)
            for pool in pools.executors:
                with pytest.raises(RuntimeError):  # shut down: takes no more work
                    pool.submit(print)

    asyncio.run(main())


@pytest.mark.parametrize("nice", [0, 3])
def test_pool_threads_run_stage_nice_steps_below_the_loop(make_settings, nice):
    import os

    def own_priority() -> int:
        return os.getpriority(os.PRIO_PROCESS, threading.get_native_id())

    base = own_priority()
    pools = Pools.start(make_settings(stage_nice=nice), cores=2)
    try:
        for pool in pools.executors:
            assert pool.submit(own_priority).result(timeout=10) == min(base + nice, 19)
    finally:
        asyncio.run(pools.close(timeout=5))
    assert own_priority() == base  # the caller's own thread is untouched


def test_threads_started_for_the_models_run_below_the_loop_too(make_settings):
    """onnxruntime's and OpenCV's own threads take the priority of the thread that made
    them: loading and warming up the models on a pool thread keeps them all below the
    loop. Made from the loop's default threads, they ran level with it."""
    import os

    from service.metrics import Metrics
    from service.runtime import Runtime

    def nice_of(tid: int) -> int:
        return os.getpriority(os.PRIO_PROCESS, tid)

    def threads() -> set[int]:
        return {int(t) for t in os.listdir("/proc/self/task")}

    base = nice_of(threading.get_native_id())
    before = threads()

    async def main() -> dict[int, int]:
        rt = await Runtime.start(make_settings(stage_nice=3, intra_op_threads=2), Metrics())
        try:
            return {tid: nice_of(tid) for tid in threads() - before}
        finally:
            await rt.stop()

    started = asyncio.run(main())
    pool_threads = 1  # at least: the model worker that ran the warm-up batch
    assert len(started) > pool_threads
    level = {tid: nice for tid, nice in started.items() if nice != min(base + 3, 19)}
    assert not level, f"threads at the loop's priority: {level} (base {base})"


def test_the_first_stage_thread_tells_the_ticket_once():
    """`Ticket.on_stage` (the edge's start gate) is called from the first stage's thread,
    as that stage begins, and not again for the stages after it."""
    calls: list[str] = []
    admission = Admission(capacity=4, timeout_s=30, retry_after_s=1)

    async def main():
        ticket = admission.admit()
        ticket.on_stage = lambda: calls.append(threading.current_thread().name)
        with ThreadPoolExecutor(1, "stage") as pool:
            await in_thread(ticket, lambda: calls.append("first stage"), pool=pool, stage="read")
            await in_thread(ticket, lambda: None, pool=pool, stage="model")
        ticket.drop()

    asyncio.run(main())
    assert len(calls) == 2 and calls[0].startswith("stage") and calls[1] == "first stage"


def test_together_raises_the_first_failure_itself_and_cancels_the_rest():
    """`offload.together` (the view estimate beside the network): both results in order;
    a failing step's own exception, not an ExceptionGroup, and the other step cancelled."""
    from service.flow.offload import together

    cancelled: list[str] = []

    async def slow() -> str:
        try:
            await asyncio.sleep(30)
        except asyncio.CancelledError:
            cancelled.append("slow")
            raise
        return "slow"

    async def fails() -> None:
        await asyncio.sleep(0)
        raise DeadlineExceeded()

    async def value(v: int) -> int:
        await asyncio.sleep(0)
        return v

    async def main():
        assert await together(value(1), value(2)) == [1, 2]
        with pytest.raises(DeadlineExceeded):
            await together(slow(), fails())

    asyncio.run(main())
    assert cancelled == ["slow"]
