"""The batching queue on its own: batch caps, FIFO, wait limit, failures, deadlines, drain."""

from __future__ import annotations

import asyncio
import threading
import time

import pytest

from service.inference.batching import Batcher, Silent
from service.inference.job_errors import BatchFailed, DeadlineExceeded, QueueFull, ShuttingDown
from tests.model_gate import ModelGate


def times_ten(payloads: list) -> list:
    """The model of these tests: every payload times ten."""
    return [p * 10 for p in payloads]


def recorder(hold: bool = False, poison: object = None) -> ModelGate:
    """A recording model; with hold=True every batch waits for `release`; a batch holding
    `poison` fails."""
    return ModelGate(
        times_ten, hold=hold, fail_when=None if poison is None else lambda ps: poison in ps
    )


def run(coro):
    return asyncio.run(coro)


def later(seconds: float = 5.0) -> float:
    return time.monotonic() + seconds


async def in_model(rec: ModelGate) -> None:
    """Until a batch of `rec` is in the model."""
    assert await asyncio.to_thread(rec.entered.wait, 10), "no batch reached the model"


async def until(condition, what: str, timeout: float = 10.0) -> None:
    """Let the loop run until `condition()` is true; fail after `timeout` s."""
    t_end = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < t_end, f"{what}: not reached within {timeout} s"
        await asyncio.sleep(0.001)


def test_results_reach_their_callers_in_batches():
    rec = recorder()

    async def main():
        b = Batcher(rec, max_batch=4, max_wait=0.05, queue_size=100)
        await b.start()
        results = await asyncio.gather(*(b.submit(i, later()) for i in range(10)))
        await b.close()
        return results

    assert run(main()) == [i * 10 for i in range(10)]
    assert all(len(batch) <= 4 for batch in rec.batches)
    assert [p for batch in rec.batches for p in batch] == list(range(10))  # FIFO
    assert len(rec.batches) <= 4  # 10 jobs in batches of up to 4, not 10 singles
    assert all(name.startswith("hairnet-model") for name in rec.threads)  # off the loop


def test_a_lone_job_waits_for_company_while_every_worker_is_busy():
    """With its one worker busy gathering, the batcher holds a lone job for company: a job
    enqueued after the first was taken joins its batch. max_wait is 60 s and the batch is
    full at two, so no timer decides it: had the first run alone, the batches would differ."""
    rec = recorder()

    async def main():
        b = Batcher(rec, max_batch=2, max_wait=60, queue_size=10)
        await b.start()
        (first,) = b.enqueue([1], later(90))
        await until(lambda: b.depth == 0, "the consumer took job 1")
        assert not rec.entered.is_set()  # taken, and waiting for company
        (second,) = b.enqueue([2], later(90))
        results = await asyncio.wait_for(asyncio.gather(first, second), 10)
        await b.close()
        return results

    assert run(main()) == [10, 20]
    assert rec.batches == [[1, 2]]


def test_max_wait_bounds_the_latency_of_a_lone_job():
    """A lone job waits at most max_wait for company, then runs alone; were it never to
    run, the 10 s timeout fails the test. How long it waited is printed, not asserted."""
    rec = recorder()
    waits = []

    class Observer(Silent):
        def queue_wait(self, seconds):
            waits.append(seconds)

        def dropped(self, reason):
            raise AssertionError(f"job dropped: {reason}")

    async def main():
        b = Batcher(rec, max_batch=8, max_wait=0.05, queue_size=10, observer=Observer())
        await b.start()
        result = await asyncio.wait_for(b.submit(1, later(20)), 10)
        await b.close()
        return result

    assert run(main()) == 10
    assert rec.batches == [[1]]
    assert len(waits) == 1
    print(f"the lone job waited {1000 * waits[0]:.1f} ms (max_wait 50 ms)")


def test_a_lone_job_does_not_wait_while_another_worker_is_idle():
    """With a second worker free, waiting for company gains nothing; once both are busy,
    jobs gather into batches again. Ordered by events: the model holds every batch until
    the test has queued what it wants behind it; max_wait 60 s, so no timer decides."""
    rec = recorder(hold=True)

    async def main():
        # max_wait 60 s: had the lone job waited for company, the 10 s timeout would fail
        lonely = Batcher(recorder(), max_batch=8, max_wait=60, queue_size=50, workers=2)
        await lonely.start()
        lone = await asyncio.wait_for(lonely.submit(1, later(90)), 10)
        await lonely.close()
        b = Batcher(rec, max_batch=4, max_wait=60, queue_size=50, workers=2)
        await b.start()
        jobs = b.enqueue([0], later(90))
        await in_model(rec)  # worker 1 holds [0] (it did not wait: worker 2 was idle)
        jobs += b.enqueue([1], later(90))
        await until(lambda: b.depth == 0, "worker 2 took job 1")
        # both workers busy now: job 1 waits for company, jobs 2-4 fill its batch
        for i in range(2, 5):
            jobs += b.enqueue([i], later(90))
        await until(lambda: len(rec.batches) == 2, "both batches in the model")
        # both held: sixteen more queue up behind them, then run in full batches
        for i in range(5, 21):
            jobs += b.enqueue([i], later(90))
        rec.release.set()
        results = await asyncio.wait_for(asyncio.gather(*jobs), 10)
        await b.close()
        return lone, results

    lone, results = run(main())
    assert lone == 10
    assert results == [i * 10 for i in range(21)]
    assert rec.batches[:2] == [[0], [1, 2, 3, 4]], rec.batches
    # first in first out, in full batches of 4 (the two workers may finish in either order)
    assert sorted(rec.batches[2:]) == [[5, 6, 7, 8], [9, 10, 11, 12], [13, 14, 15, 16],
                                       [17, 18, 19, 20]]  # fmt: skip


def test_no_batching_runs_singles():
    rec = recorder()

    async def main():
        b = Batcher(rec, max_batch=1, max_wait=0.0, queue_size=50)
        await b.start()
        await asyncio.gather(*(b.submit(i, later()) for i in range(5)))
        await b.close()

    run(main())
    assert rec.batches == [[0], [1], [2], [3], [4]]


def test_failure_fails_that_batch_only():
    rec = recorder(poison=3)

    async def main():
        b = Batcher(rec, max_batch=4, max_wait=0.02, queue_size=50)
        await b.start()
        first = await asyncio.gather(
            *(b.submit(i, later()) for i in range(4)), return_exceptions=True
        )
        after = await b.submit(7, later())
        await b.close()
        return first, after

    first, after = run(main())
    assert all(isinstance(r, BatchFailed) for r in first)
    assert "injected model failure" in str(first[0])
    assert after == 70  # the next batch is fine


def test_queue_full_is_refused_at_once():
    """enqueue is synchronous: a full queue refuses without waiting for room."""
    rec = recorder(hold=True)

    async def main():
        b = Batcher(rec, max_batch=1, max_wait=0.0, queue_size=2)
        await b.start()
        running = asyncio.ensure_future(b.submit(0, later()))
        await in_model(rec)  # job 0 is in the model now
        queued = b.enqueue([1, 2], later())
        with pytest.raises(QueueFull):
            b.enqueue([3], later())
        assert b.depth == 2  # the refused job left no trace
        rec.release.set()
        results = await asyncio.gather(running, *queued)
        await b.close()
        return results

    assert run(main()) == [0, 10, 20]


def test_expired_jobs_are_dropped_before_model_time():
    rec = recorder(hold=True)

    async def main():
        b = Batcher(rec, max_batch=1, max_wait=0.0, queue_size=10)
        await b.start()
        slow = asyncio.ensure_future(b.submit(0, later()))
        await in_model(rec)
        doomed = b.enqueue([1], time.monotonic())[0]  # expired by the time 0 is done
        rec.release.set()
        with pytest.raises(DeadlineExceeded):
            await doomed
        assert await slow == 0
        await b.close()

    run(main())
    assert rec.batches == [[0]]  # job 1 never reached the model


def test_submit_raises_deadline_and_cancels_its_job():
    rec = recorder(hold=True)

    async def main():
        b = Batcher(rec, max_batch=1, max_wait=0.0, queue_size=10)
        await b.start()
        first = asyncio.ensure_future(b.submit(0, later()))
        await in_model(rec)
        with pytest.raises(DeadlineExceeded):
            await b.submit(1, time.monotonic() + 0.05)  # while 0 is still in the model
        rec.release.set()
        await first
        await b.close()  # drains: job 1, cancelled, is dropped there

    run(main())
    assert rec.batches == [[0]]


@pytest.mark.parametrize("workers, max_wait", [(1, 0.0), (2, 0.0), (2, 0.03), (3, 0.03)])
def test_close_drains_accepted_jobs_and_refuses_new_ones(workers, max_wait):
    """close() refuses new jobs at once and waits for the accepted ones: it is still
    waiting while a batch is held in the model, and every accepted job gets its result."""
    rec = recorder(hold=True)

    async def main():
        b = Batcher(rec, max_batch=2, max_wait=max_wait, queue_size=10, workers=workers)
        await b.start()
        jobs = [asyncio.ensure_future(b.submit(i, later(30))) for i in range(5)]
        await in_model(rec)  # a batch held in the model, the other jobs queued or gathering
        closing = asyncio.ensure_future(b.close(timeout=30))
        await asyncio.sleep(0)  # close() has begun: it refuses at once
        with pytest.raises(ShuttingDown):
            b.enqueue([9], later())
        assert not closing.done() and not any(j.done() for j in jobs)
        rec.release.set()
        results = await asyncio.gather(*jobs)
        await closing
        return results

    assert run(main()) == [0, 10, 20, 30, 40]
    assert sorted(p for batch in rec.batches for p in batch) == [0, 1, 2, 3, 4]


def test_several_workers_run_batches_in_parallel():
    """Four single batches meet at a barrier inside the model: only possible when all four
    run at once (in a row, the first would wait there until the barrier's timeout)."""
    rec = recorder()
    barrier = threading.Barrier(4, timeout=10)

    def run_batch(payloads):
        barrier.wait()
        return rec(payloads)

    async def main():
        b = Batcher(run_batch, max_batch=1, max_wait=0.0, queue_size=10, workers=4)
        await b.start()
        results = await asyncio.gather(*(b.submit(i, later()) for i in range(4)))
        await b.close()
        return results

    assert run(main()) == [0, 10, 20, 30]
    assert len(rec.threads) == 4


def test_wrong_result_count_fails_the_batch():
    async def main():
        b = Batcher(lambda payloads: [1], max_batch=4, max_wait=0.02, queue_size=10)
        await b.start()
        out = await asyncio.gather(
            b.submit(1, later()), b.submit(2, later()), return_exceptions=True
        )
        await b.close()
        return out

    out = run(main())
    assert all(isinstance(r, BatchFailed) for r in out)


def test_invalid_configuration():
    with pytest.raises(ValueError, match="max_batch, queue_size and workers must be"):
        Batcher(lambda p: p, max_batch=0)
