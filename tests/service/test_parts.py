"""Slices of a strand loop run side by side (service/reconstruct/parts.py)."""

from __future__ import annotations

import threading
import time
from concurrent.futures import ThreadPoolExecutor

import pytest

from service.reconstruct.parts import in_parts


def test_uneven_pieces_go_to_whichever_thread_is_free():
    """Eight pieces, the first slow: whichever thread took it keeps it while the other
    takes the seven others (one slice a thread would have left four behind it)."""
    taken: dict[int, int] = {}
    slow = threading.Event()

    def run(lo: int, hi: int) -> None:
        taken[lo] = threading.get_ident()
        if lo == 0:
            slow.wait(2.0)  # released once every other piece has run
        elif len(taken) == 8:
            slow.set()

    with ThreadPoolExecutor(1) as pool:
        in_parts(80, 2, run, pool, pieces=8)
    assert sorted(taken) == list(range(0, 80, 10))
    assert slow.is_set()  # the other seven ran while piece 0 waited
    assert taken[0] not in {taken[lo] for lo in range(10, 80, 10)}


def test_every_slice_runs_once_and_without_a_pool_here():
    seen: dict[tuple[int, int], int] = {}

    def run(lo: int, hi: int) -> None:
        seen[(lo, hi)] = threading.get_ident()

    with ThreadPoolExecutor(2) as pool:
        in_parts(9, 3, run, pool)
    assert sorted(seen) == [(0, 3), (3, 6), (6, 9)]
    seen.clear()
    in_parts(9, 3, run)  # no pool: one slice, here
    assert seen == {(0, 9): threading.get_ident()}


def test_a_failing_slice_is_raised_after_the_others_end():
    running = []

    def run(lo: int, hi: int) -> None:
        running.append(lo)
        if lo > 0:
            raise ValueError(f"slice {lo}")
        time.sleep(0.05)
        running.remove(lo)

    with ThreadPoolExecutor(2) as pool, pytest.raises(ValueError, match="slice 5"):
        in_parts(10, 2, run, pool)
    assert 0 not in running  # the slow slice had ended (or never began) when it was raised
