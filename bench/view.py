"""How well and how fast an orientation image's view is told from its label channel.

    python -m bench.view [--data data/val-fit] [-n 64]

For the first -n (hairstyle, view) samples of a shard folder made by `training.synth`,
`service.reconstruct.view.estimate_view` on the label as an uploaded orientation PNG's
(snapped to background / body / hair), against the view the sample was rendered from:
per parameter the mean and median absolute error, and the milliseconds per estimate
(median, in this process, after the silhouette bank is built).
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--data", default="data/val-fit", help="a folder of synth shards")
    p.add_argument("-n", type=int, default=64, help="samples (hairstyle-major)")
    a = p.parse_args()

    from hairnet import orientation
    from hairnet.bust import Bust
    from service.reconstruct.view import NAMES, estimate_view, warm_up
    from training.data import shard_paths

    samples = []
    for path in shard_paths(a.data):
        shard = np.load(path)
        images, views = shard["images"], shard["views"]
        for h in range(len(images)):
            for v in range(images.shape[1]):
                label = orientation.from_bgr8(images[h, v].transpose(1, 2, 0))
                samples.append((label, views[h, v]))
        if len(samples) >= a.n:
            break
    samples = samples[: a.n]
    bust = Bust()
    warm_up(bust)
    estimate_view(samples[0][0], bust)  # compiled, cached
    errors, seconds = [], []
    for image, truth in samples:
        t0 = time.perf_counter()
        found = estimate_view(image, bust)
        seconds.append(time.perf_counter() - t0)
        errors.append(np.abs(found.as_array() - truth))
    e = np.array(errors)
    print(f"{len(samples)} samples of {a.data}; {1e3 * statistics.median(seconds):.1f} ms each")
    print(f"{'':8}" + "".join(f"{n:>8}" for n in NAMES) + "   (degrees, metres)")
    print(f"{'mean':8}" + "".join(f"{x:8.3f}" for x in e.mean(0)))
    print(f"{'median':8}" + "".join(f"{x:8.3f}" for x in np.median(e, 0)))


if __name__ == "__main__":
    main()
