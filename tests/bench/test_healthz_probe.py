"""bench.throughput.Prober: /healthz polled from its own process while the block runs."""

from __future__ import annotations

import time

from bench.throughput import Prober, refusing_server


def test_the_probe_process_reports_its_latencies():
    with refusing_server() as url:  # answers every GET with a 200
        with Prober(url) as probe:
            time.sleep(0.3)
    assert probe.failures == 0
    assert len(probe.latencies) >= 5  # every 10 ms for 0.3 s, slower on a busy machine
    assert all(0 < x < 5 for x in probe.latencies)


def test_a_server_that_is_gone_counts_as_failures():
    with refusing_server() as url:
        pass  # stopped: nothing listens there now
    with Prober(url) as probe:
        time.sleep(0.1)
    assert probe.latencies == [] and probe.failures >= 1
