"""The fitting stage on photos: reprojection with and without it, and what it costs.

    python -m bench.fit [--model DIR] [--photos tests/data] [--strands 1024,9000] [-n 20]

For every photo (JPEG/PNG) in --photos, and scikit-image's astronaut portrait (the
tests' other photo, tests/data/README.md): the service's preprocessing (its own
orientation image and head-pose view), the network at each --strands density (1K;
mirror-averaged as the service answers, `HAIRNET_MIRROR_AVERAGE`), the answer unfitted
and fitted with one and with two passes (`HAIRNET_FIT_RETRACE`: the service traces
photos twice by default), and the reprojection of each in that view
against the photo's own hair region (silhouette IoU, orientation error in degrees:
`service.reconstruct.reprojection.reprojection`). Then, on the first photo, the latency
of the reconstruction stage with fit off and on (as the service fits photos) at 1K and
9K strands in the same run (median of -n runs; the fitting stage alone in the `fit`
column), in process on this machine's cores.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

from bench._common import model_dir, photo_jpeg


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--model", default=None)
    p.add_argument("--photos", default="tests/data")
    p.add_argument("-n", type=int, default=20, help="timed runs per density and mode")
    p.add_argument(
        "--strands", type=lambda t: [int(x) for x in t.split(",")], default=[1024],
        help="densities of the reprojection table, comma-separated",
    )  # fmt: skip
    a = p.parse_args()

    import numpy as np

    from service.flow import deliver
    from service.inference.model import HairNetModel
    from service.inference.strand_jobs import StrandJob, run_batch
    from service.preprocess import preprocess
    from service.reconstruct import fit, reprojection
    from service.reconstruct.density import GridCache
    from service.runtime import Runtime
    from service.settings import Settings

    folder = model_dir(a.model)
    model = HairNetModel.load(folder, intra_op_threads=2)
    grids = GridCache(model.bust, model.scalp)
    settings = Settings(model_dir=folder)

    def with_retrace(mode: str) -> Runtime:  # `HAIRNET_FIT_RETRACE`: never, photo, always
        changed = settings.model_copy(update={"fit_retrace": mode})
        return Runtime(changed, model, None, grids, None, pipeline_params(), {})

    runtime = with_retrace(settings.fit_retrace)  # as the service fits
    mirror = settings.mirror_average  # and answers
    once, twice = with_retrace("never"), with_retrace("always")
    fit.warm_up()
    photos = {
        x.name: x.read_bytes()
        for x in sorted(Path(a.photos).iterdir())
        if x.suffix.lower() in (".jpg", ".png")
    }
    photos["skimage astronaut"] = photo_jpeg()
    print(f"model {folder}; {len(photos) - 1} photos in {a.photos} and skimage's astronaut")
    used = 2 if runtime.fit_params_for(True).retrace else 1
    print(f"IoU and orientation error (°): unfitted, 1 and 2 passes (the service: {used})")
    heads = ["IoU off", "IoU 1", "IoU 2", "ori off", "ori 1", "ori 2"]
    print(f"{'photo':24} {'strands':>7} " + " ".join(f"{h:>8}" for h in heads))
    first = None
    scores = []
    for name, data in photos.items():
        result = preprocess(data)
        image, view = np.ascontiguousarray(result.image, np.float32), result.view
        first = first or (image, view)
        target = deliver.FitTarget(image, view, photo=True)
        for count in a.strands:
            grid = grids(count)
            job = StrandJob(image=image, grid=grid, mirror_average=mirror)
            out = run_batch(model, [job])[0]
            answers = [deliver.finish(runtime, out, grid, True)] + [
                deliver.finish(rt, out, grid, True, deliver.fit_change(rt, out, grid, target))
                for rt in (once, twice)
            ]
            r = [reprojection.reprojection(x, image, view, model.bust) for x in answers]
            scores.append([x["iou"] for x in r] + [x["orientation_deg"] for x in r])
            print(f"{name:24} {count:>7} " + " ".join(f"{x:>8.3f}" for x in scores[-1][:3])
                  + " " + " ".join(f"{x:>8.1f}" for x in scores[-1][3:]))  # fmt: skip
    mean = np.mean(scores, axis=0)
    print(f"{'mean':24} {'':>7} " + " ".join(f"{x:>8.3f}" for x in mean[:3])
          + " " + " ".join(f"{x:>8.1f}" for x in mean[3:]))  # fmt: skip
    target = deliver.FitTarget(*first, photo=True)
    image, view = first
    print(f"\nlatency, median of {a.n} (ms): reconstruct = fit + finish; fit off / on")
    print(f"{'strands':>8} {'off':>8} {'on':>8} {'fit':>8} {'added':>8}")
    for count in (1024, 9000):
        grid = grids(count)
        job = StrandJob(image=image, grid=grid, mirror_average=mirror)
        out = run_batch(model, [job])[0]
        t_off, t_on, t_fit = [], [], []
        for _ in range(a.n):
            t0 = time.perf_counter()
            deliver.finish(runtime, out, grid, True)
            t1 = time.perf_counter()
            change = deliver.fit_change(runtime, out, grid, target)
            t2 = time.perf_counter()
            deliver.finish(runtime, out, grid, True, change)
            t3 = time.perf_counter()
            t_off.append(t1 - t0)
            t_on.append(t3 - t1)
            t_fit.append(t2 - t1)
        off, on = statistics.median(t_off) * 1e3, statistics.median(t_on) * 1e3
        print(
            f"{count:>8} {off:>8.1f} {on:>8.1f} {statistics.median(t_fit) * 1e3:>8.1f} "
            f"{on - off:>8.1f}"
        )


def pipeline_params():
    from service.reconstruct.refine import RefineParams

    return RefineParams()


if __name__ == "__main__":
    main()
