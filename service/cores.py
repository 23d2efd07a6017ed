"""The CPU cores this process may use: the default number of model workers, the sizes of the
stage and refine pools (service/pools.py) and the photo preprocessing's threads follow it."""

from __future__ import annotations

import os


def cpu_cores() -> int:
    """CPU cores this process may use (affinity-aware), at least 1."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)
