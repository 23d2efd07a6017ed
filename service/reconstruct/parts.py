"""One compiled loop over strands cut into slices that run side by side: the kernels
release the GIL, so a thread per core runs at once (refinement's large counts, the
fitting's guides)."""

from __future__ import annotations

import threading
from collections.abc import Callable
from concurrent.futures import Executor, ThreadPoolExecutor

import numpy as np

# pieces a thread for uneven work: the fitting's seen strands, most of its work, lie
# together on the scalp grid, so one slice a thread would leave one of them most of it
UNEVEN = 4


def in_parts(
    n: int,
    parts: int,
    run: Callable[[int, int], None],
    pool: Executor | None = None,
    own_pool: bool = False,
    pieces: int | None = None,
) -> None:
    """`run(lo, hi)` over contiguous slices of range(n) by `parts` threads: the calling
    one and parts − 1 of `pool` (None: a pool made for this call with `own_pool`, else
    all of it runs here as one slice). Returns when every slice has; the first failure
    is raised, after the others have ended (they write into shared arrays).

    pieces : how many slices (default: one a thread); each thread takes the next one
        left as it finishes one, so uneven work evens out (`UNEVEN` a thread).
    """
    parts = max(1, min(parts, n))
    if parts == 1 or (pool is None and not own_pool):
        run(0, n)
        return
    edges = np.linspace(0, n, max(parts, min(pieces or parts, n)) + 1).astype(int)
    left = iter(zip(edges[:-1].tolist(), edges[1:].tolist(), strict=True))
    lock = threading.Lock()

    def work() -> None:
        while True:
            with lock:
                piece = next(left, None)
            if piece is None:
                return
            run(*piece)

    own = ThreadPoolExecutor(parts - 1, thread_name_prefix="parts") if pool is None else None
    runner = pool if pool is not None else own
    try:
        rest = [runner.submit(work) for _ in range(parts - 1)]
        try:
            work()
        finally:  # every piece is taken: a pool thread that has not started finds none
            for f in rest:
                f.cancel()
            failures = [f.exception() for f in rest if not f.cancelled()]
        for exc in failures:
            if exc is not None:
                raise exc
    finally:
        if own is not None:
            own.shutdown(wait=True)
