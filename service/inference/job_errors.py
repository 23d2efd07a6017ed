"""How a job ends without its result: the batching queue's refusals and failures, and the
request deadline every stage checks (`service.error_answers` turns each into its answer)."""

from __future__ import annotations


class QueueFull(Exception):
    """The queue holds `queue_size` jobs; the caller should retry later."""


class DeadlineExceeded(Exception):
    """The job's deadline passed before its result was ready."""


class ShuttingDown(Exception):
    """The batcher is draining and accepts no new jobs."""


class BatchFailed(Exception):
    """The model raised while running the batch this job was in."""
