"""One compiled loop over strands cut into slices that run side by side: the kernels
release the GIL, so a slice per core runs at once (refinement's large counts, the
fitting's guides)."""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import Executor, ThreadPoolExecutor

import numpy as np


def in_parts(
    n: int,
    parts: int,
    run: Callable[[int, int], None],
    pool: Executor | None = None,
    own_pool: bool = False,
    cost: np.ndarray | None = None,
) -> None:
    """`run(lo, hi)` over `parts` contiguous slices of range(n): the first in the calling
    thread, the others on `pool` (None: a pool made for this call with `own_pool`, else
    the slices run one after the other here). Returns when every slice has; the first
    failure is raised, after the others have ended (they write into shared arrays).

    cost : (n,) float, each item's work: the slices take equal shares of it (None: of
        the items). The fitting's seen strands lie together on the scalp grid, so equal
        counts leave one thread most of the tracing."""
    parts = max(1, min(parts, n))
    if parts == 1 or (pool is None and not own_pool):
        run(0, n)
        return
    edges = slice_edges(n, parts, cost)
    own = ThreadPoolExecutor(parts - 1, thread_name_prefix="parts") if pool is None else None
    runner = pool if pool is not None else own
    try:
        slices = zip(edges[1:-1], edges[2:], strict=True)
        rest = [runner.submit(run, int(lo), int(hi)) for lo, hi in slices]
        try:
            run(0, int(edges[1]))
        finally:
            failures = [f.exception() for f in rest]
        for exc in failures:
            if exc is not None:
                raise exc
    finally:
        if own is not None:
            own.shutdown(wait=True)


def slice_edges(n: int, parts: int, cost: np.ndarray | None = None) -> np.ndarray:
    """(parts + 1,) int edges of `parts` contiguous slices of range(n), none empty, that
    share `cost` ((n,) float ≥ 0; None: the count) as evenly as whole items allow."""
    if cost is None or not np.sum(cost) > 0:
        return np.linspace(0, n, parts + 1).astype(int)
    total = np.cumsum(cost, dtype=np.float64)
    edges = [0]
    for k in range(1, parts):
        share = total[-1] * k / parts
        cut = int(np.searchsorted(total, share))  # the item whose cost crosses the share
        if cut < n - 1 and total[cut] - share < share - (total[cut - 1] if cut else 0.0):
            cut += 1  # it goes to this slice when that lands nearer the share
        edges.append(min(max(cut, edges[-1] + 1), n - (parts - k)))  # none empty
    edges.append(n)
    return np.asarray(edges)
