"""The /proc readings the benchmark scripts print (bench._common.Server)."""

from __future__ import annotations

import os
import sys
import threading
import time

import pytest

from bench._common import Server

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")


def _spin(seconds: float) -> None:
    t_end = time.thread_time() + seconds
    while time.thread_time() < t_end:
        pass


def test_cpu_seconds_splits_the_main_thread_from_the_others():
    me = Server(url="", pid=os.getpid())
    assert threading.current_thread() is threading.main_thread()  # pytest runs tests here
    main0, others0 = me.cpu_seconds()
    worker = threading.Thread(target=_spin, args=(0.3,))
    worker.start()
    worker.join()
    main1, others1 = me.cpu_seconds()
    _spin(0.3)
    main2, others2 = me.cpu_seconds()
    assert others1 - others0 >= 0.2 and main1 - main0 < 0.15  # the worker's time
    assert main2 - main1 >= 0.2 and others2 - others1 < 0.15  # the main thread's


def test_peak_rss_grows_with_a_large_allocation():
    me = Server(url="", pid=os.getpid())
    before = me.peak_rss_mb()
    block = bytearray(200 * 1024 * 1024)
    block[::4096] = b"x" * len(block[::4096])  # touch every page
    assert me.peak_rss_mb() >= before + 150 or before > 1000
