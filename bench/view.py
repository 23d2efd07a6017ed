"""How well and how fast an orientation image's view is told without a `view` field.

    python -m bench.view [--data data/val-fit-v4] [-n 160] [--model models/hairnet-v1]

For the first -n (hairstyle, view) samples of a shard folder made by `training.synth`,
each read as an uploaded orientation PNG is (`orientation.from_bgr8`), against the view
the sample was rendered from, per parameter the mean and median absolute error and the
milliseconds per estimate (median, in this process, after warm-up):

- the label search (`service.reconstruct.view.estimate_view`, the fallback);
- the model's view head (`service.inference.view_head`) on the codes of its fp32 and its
  int8 encoder (the head runs after the network; its time is its own, not the encoder's).
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np


def _report(name: str, errors: list, seconds: list) -> None:
    e = np.array(errors)
    print(f"{name}: {1e3 * statistics.median(seconds):.2f} ms each")
    print(f"  {'mean':8}" + "".join(f"{x:8.3f}" for x in e.mean(0)))
    print(f"  {'median':8}" + "".join(f"{x:8.3f}" for x in np.median(e, 0)))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--data", default="data/val-fit-v4", help="a folder of synth shards")
    p.add_argument("-n", type=int, default=160, help="samples (hairstyle-major)")
    p.add_argument("--model", default="models/hairnet-v1", help="model folder (its view head)")
    a = p.parse_args()

    from hairnet import orientation
    from service.inference.model import HairNetModel
    from service.reconstruct.view import NAMES, estimate_view, warm_up
    from training.data import shard_paths

    samples = []
    for path in shard_paths(a.data):
        shard = np.load(path)
        images, views = shard["images"], shard["views"]
        for h in range(len(images)):
            for v in range(images.shape[1]):
                image = orientation.from_bgr8(images[h, v].transpose(1, 2, 0))
                samples.append((image, views[h, v]))
        if len(samples) >= a.n:
            break
    samples = samples[: a.n]
    print(f"{len(samples)} samples of {a.data}; columns {' '.join(NAMES)} (degrees, metres)")

    models = {p: HairNetModel.load(a.model, precision=p) for p in ("fp32", "int8")}
    bust = models["fp32"].bust
    warm_up(bust)
    estimate_view(samples[0][0], bust)  # compiled, cached
    errors, seconds = [], []
    for image, truth in samples:
        t0 = time.perf_counter()
        found = estimate_view(image, bust)
        seconds.append(time.perf_counter() - t0)
        errors.append(np.abs(found.as_array() - truth))
    _report("label search", errors, seconds)

    for precision, model in models.items():
        head = model.view_head
        if head is None:
            print(f"{a.model} has no view head")
            break
        errors, seconds = [], []
        for image, truth in samples:
            z = model.encode(image[None])[0]
            t0 = time.perf_counter()
            found = head(z, image)
            seconds.append(time.perf_counter() - t0)
            errors.append(np.abs(found.as_array() - truth))
        _report(f"view head, {precision} encoder", errors, seconds)


if __name__ == "__main__":
    main()
