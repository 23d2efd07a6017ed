"""The fitting stage on photos: reprojection with and without it, and what it costs.

    python -m bench.fit [--model DIR] [--photos tests/data] [-n 20]

For every photo (JPEG/PNG) in --photos, and scikit-image's astronaut portrait (the
tests' other photo, tests/data/README.md): the service's preprocessing (its own
orientation image and head-pose view), the network at 1K strands, the answer unfitted
and fitted as the service fits a photo (`HAIRNET_FIT_RETRACE`, photos traced twice by
default), and the reprojection of each in that view against the photo's own hair
region (silhouette IoU, orientation error in degrees: `service.reconstruct.reprojection.
reprojection`). Then, on the first photo, the latency of the reconstruction stage with
fit off and on at 1K and 9K strands in the same run (median of -n runs; the fitting
stage alone in the `fit` column), in process on this machine's cores.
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
    runtime = Runtime(settings, model, None, grids, None, pipeline_params(), {})
    fit.warm_up()
    photos = {
        x.name: x.read_bytes()
        for x in sorted(Path(a.photos).iterdir())
        if x.suffix.lower() in (".jpg", ".png")
    }
    photos["skimage astronaut"] = photo_jpeg()
    print(f"model {folder}; {len(photos) - 1} photos in {a.photos} and skimage's astronaut")
    print(f"{'photo':24} {'IoU off':>8} {'IoU on':>8} {'ori off':>8} {'ori on':>8}")
    first = None
    scores = []
    for name, data in photos.items():
        result = preprocess(data)
        image, view = np.ascontiguousarray(result.image, np.float32), result.view
        first = first or (image, view)
        grid = grids(1024)
        out = run_batch(model, [StrandJob(image=image, grid=grid)])[0]
        target = deliver.FitTarget(image, view, photo=True)
        off = deliver.finish(runtime, out, grid, True)
        on = deliver.finish(
            runtime, out, grid, True, deliver.fit_change(runtime, out, grid, target)
        )
        r_off = reprojection.reprojection(off, image, view, model.bust)
        r_on = reprojection.reprojection(on, image, view, model.bust)
        scores.append(
            [r_off["iou"], r_on["iou"], r_off["orientation_deg"], r_on["orientation_deg"]]
        )
        print(f"{name:24} " + " ".join(f"{x:>8.3f}" for x in scores[-1][:2])
              + " " + " ".join(f"{x:>8.1f}" for x in scores[-1][2:]))  # fmt: skip
    mean = np.mean(scores, axis=0)
    print(f"{'mean':24} {mean[0]:>8.3f} {mean[1]:>8.3f} {mean[2]:>8.1f} {mean[3]:>8.1f}")
    image, view = first
    target = deliver.FitTarget(image, view, photo=True)
    print(f"\nlatency, median of {a.n} (ms): reconstruct = fit + finish; fit off / on")
    print(f"{'strands':>8} {'off':>8} {'on':>8} {'fit':>8} {'added':>8}")
    for count in (1024, 9000):
        grid = grids(count)
        out = run_batch(model, [StrandJob(image=image, grid=grid)])[0]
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
