"""End-to-end /reconstruct latency at 1K, 9K and 30K strands with a binary format.

    python -m bench.e2e [--model DIR] [--precision fp32|int8] [--format data] [-n 20]
        [--fit true|false|both] [--mirror true|false|both] [--view rx,ry,rz,tx,ty,tz]

Starts `python -m service` on 127.0.0.1, sends one request at a time (an orientation
image, so the figures are the network and reconstruction, not the photo preprocessing;
`--photo` uses skimage's astronaut portrait instead) and prints p50 / p95 of the whole
request, measured by the client, and the median of each stage from the Server-Timing
header, and the service's peak resident memory so far. `--fit both` runs every density
with fit off and on, alternating request by request (same run, same load), and so does
`--mirror both` with mirror averaging off and on (the form field `mirror`); `--view`
sends the orientation image's view (else the service estimates it, the `view` stage).
Targets on 2 cores (issue 5): p50 ≤ 150 ms at 1K strands, ≤ 500 ms at 30K.
"""

from __future__ import annotations

import argparse
import statistics
import time

import httpx

from bench._common import model_dir, orientation_png, pct, photo_jpeg, server_timing, service
from hairnet.formats import FORMATS
from hairnet.model_folder import PRECISIONS
from service.answers.fields import STAGES


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--model", default=None)
    p.add_argument("--precision", default="fp32", choices=PRECISIONS)
    p.add_argument("--format", default="data", choices=list(FORMATS))
    p.add_argument("-n", type=int, default=20, help="requests per density")
    p.add_argument("--strands", default="1024,9000,30000")
    p.add_argument("--refine", default="true")
    p.add_argument("--photo", action="store_true")
    p.add_argument("--threads", type=int, default=1, help="onnxruntime threads a run")
    p.add_argument("--fit", default="true", choices=["true", "false", "both"])
    p.add_argument("--mirror", default="true", choices=["true", "false", "both"])
    p.add_argument("--view", default=None, help="view field for the orientation image")
    a = p.parse_args()
    folder = model_dir(a.model)
    env = {
        "HAIRNET_MODEL_DIR": str(folder),
        "HAIRNET_PRECISION": a.precision,
        "HAIRNET_INTRA_OP_THREADS": str(a.threads),
        "HAIRNET_MAX_WAIT_MS": "0",
    }
    if a.photo:
        image, data = ("portrait.jpg", photo_jpeg(), "image/jpeg"), {}
    else:
        image, data = ("o.png", orientation_png(), "image/png"), {"input": "orientation"}
        if a.view:
            data["view"] = a.view
    print(
        f"model {folder} ({a.precision}), format {a.format}, refine {a.refine}, "
        f"{'photo' if a.photo else 'orientation input'}, {a.n} requests each, fit {a.fit}, "
        f"mirror {a.mirror}, {a.threads} threads"
    )
    print(
        f"{'strands':>8} {'fit':>5} {'mirror':>6} {'p50 ms':>8} {'p95 ms':>8}  "
        + " ".join(f"{s:>8.8}" for s in STAGES)
        + f" {'peak RSS':>9}"
    )
    with service(env) as server, httpx.Client(timeout=120) as client:
        url = server.url
        both = ["false", "true"]
        modes = [
            (fit, mirror)
            for fit in (both if a.fit == "both" else [a.fit])
            for mirror in (both if a.mirror == "both" else [a.mirror])
        ]
        for count in map(int, a.strands.split(",")):
            base = {**data, "strands": str(count), "format": a.format, "refine": a.refine}
            fields = {m: {**base, "fit": m[0], "mirror": m[1]} for m in modes}
            total = {m: [] for m in modes}
            stages = {m: {s: [] for s in STAGES} for m in modes}
            for m in modes:  # warm
                client.post(url + "/reconstruct", files={"image": image}, data=fields[m])
            for _ in range(a.n):
                for m in modes:
                    t0 = time.perf_counter()
                    r = client.post(url + "/reconstruct", files={"image": image}, data=fields[m])
                    total[m].append(1000 * (time.perf_counter() - t0))
                    r.raise_for_status()
                    timing = server_timing(r.headers["server-timing"])
                    for s in STAGES:
                        stages[m][s].append(timing.get(s, 0.0))
            for m in modes:
                print(
                    f"{count:>8} {m[0]:>5} {m[1]:>6} {pct(total[m], 50):>8.1f} "
                    f"{pct(total[m], 95):>8.1f}  "
                    + " ".join(f"{statistics.median(stages[m][s]):>8.1f}" for s in STAGES)
                    + f" {server.peak_rss_mb():>6.0f} MB"
                )


if __name__ == "__main__":
    main()
