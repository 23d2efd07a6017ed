"""GET /healthz every 10 ms, from a process of its own, until its stdin closes.

    python -m bench.healthz_probe HOST PORT

Prints `ready` after its first try, and at the end one JSON line:
{"latencies": [seconds, ...], "failures": N}. Its own process, so that the latencies are the
server's: a probe thread beside the burst client or the hostile suite's threads waited for
their interpreter lock too (`bench.throughput.Prober` runs it).
"""

from __future__ import annotations

import http.client
import json
import sys
import threading
import time


def main() -> None:
    host, port = sys.argv[1], int(sys.argv[2])
    stop = threading.Event()
    threading.Thread(target=lambda: (sys.stdin.read(), stop.set()), daemon=True).start()
    latencies: list[float] = []
    failures = 0
    conn = http.client.HTTPConnection(host, port, timeout=30)
    while not stop.is_set():
        t0 = time.perf_counter()
        try:
            conn.request("GET", "/healthz")
            r = conn.getresponse()
            r.read()
            ok = r.status == 200
        except (OSError, http.client.HTTPException):
            ok = False
            conn.close()
            conn = http.client.HTTPConnection(host, port, timeout=30)
        if ok:
            latencies.append(time.perf_counter() - t0)
        else:
            failures += 1
        if len(latencies) + failures == 1:
            print("ready", flush=True)
        stop.wait(0.01)
    conn.close()
    print(json.dumps({"latencies": latencies, "failures": failures}), flush=True)


if __name__ == "__main__":
    main()
