"""Slices of a strand loop run side by side (service/reconstruct/parts.py)."""

from __future__ import annotations

import threading
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

from service.reconstruct.parts import in_parts, slice_edges


@pytest.mark.parametrize("n, parts", [(10, 2), (7, 3), (2, 2), (1000, 4)])
def test_slices_cover_every_item_once_and_none_is_empty(n, parts):
    cost = np.random.default_rng(n).exponential(size=n)
    for c in (None, cost, np.zeros(n)):
        edges = slice_edges(n, parts, c)
        assert edges[0] == 0 and edges[-1] == n and len(edges) == parts + 1
        assert (np.diff(edges) >= 1).all()


def test_slices_share_the_cost_not_the_count():
    """The seen strands lie together: 100 cheap items then 100 costly ones are cut
    inside the costly run, near half of the cost each."""
    cost = np.r_[np.full(100, 0.01), np.ones(100)]
    lo, cut, hi = slice_edges(200, 2, cost)
    assert 140 <= cut <= 160
    assert abs(cost[:cut].sum() - cost[cut:].sum()) <= 1.0


def test_every_slice_runs_and_the_first_in_the_calling_thread():
    seen: dict[tuple[int, int], int] = {}

    def run(lo: int, hi: int) -> None:
        seen[(lo, hi)] = threading.get_ident()

    with ThreadPoolExecutor(2) as pool:
        in_parts(9, 3, run, pool)
    assert sorted(seen) == [(0, 3), (3, 6), (6, 9)]
    assert seen[(0, 3)] == threading.get_ident()
    seen.clear()
    in_parts(9, 3, run)  # no pool: one slice, here
    assert list(seen) == [(0, 9)]


def test_a_failing_slice_is_raised_after_the_others_end():
    ended = []

    def run(lo: int, hi: int) -> None:
        if lo > 0:
            raise ValueError(f"slice {lo}")
        ended.append(lo)

    with ThreadPoolExecutor(2) as pool, pytest.raises(ValueError, match="slice"):
        in_parts(10, 2, run, pool)
    assert ended == [0]
