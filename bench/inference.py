"""HairNet inference latency: onnxruntime (fp32 and the small variant) beside PyTorch eager,
on the same weights, 2 threads, medians.

    python bench/inference.py --config configs/paper.json          # random weights
    python bench/inference.py --config configs/cpu-half.json
    python bench/inference.py --checkpoint runs/cpu-half/ckpt-best.pt --model models/cpu-half

Without --model the weights are exported to a temporary folder first (fp32 graphs, and
int8 QDQ calibrated on image-like fakes: timing only; the small variant's accuracy is
export's business). onnxruntime sessions run with `session.intra_op.allow_spinning = 0`:
with chained sessions a spinning pool steals the cores from the next graph (docs/SPEC.md §10: 2×).

Rows: image → features (encoder + decoder) at batch 1 and 8, and the strand decoder on
features already upsampled to 32² (1K strands), 96² (9K) and 173² (30K), batch 1 and 8.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run as a script from anywhere

from hairnet.model_folder import ENCODER, SMALL  # noqa: E402
from training.export import (  # noqa: E402
    OnnxHairNet,
    export_graphs,
    fallback_images,
    quantize_int8,
)
from training.model import HairNet, ModelConfig, describe  # noqa: E402

GRIDS = (32, 96, 173)


def median_ms(fn, repeats: int, budget_s: float) -> float:
    """Median wall time of fn() in ms after one warm-up; fewer repeats for slow calls."""
    t = time.perf_counter()
    fn()
    first = time.perf_counter() - t
    n = int(max(3, min(repeats, budget_s / max(first, 1e-6))))
    times = []
    for _ in range(n):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return 1e3 * statistics.median(times)


def build(args: argparse.Namespace) -> HairNet:
    if args.checkpoint:
        return HairNet.from_checkpoint(args.checkpoint)
    cfg = json.loads(Path(args.config).read_text())
    keys = ModelConfig.__dataclass_fields__
    torch.manual_seed(0)
    return HairNet(ModelConfig(**{k: v for k, v in cfg.items() if k in keys})).eval()


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--config", help="training config: random weights of that size")
    src.add_argument("--checkpoint", help="training checkpoint")
    p.add_argument("--model", help="exported model folder of the same weights")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--repeats", type=int, default=10)
    p.add_argument("--budget", type=float, default=6.0, help="seconds per cell, roughly")
    p.add_argument("--batches", type=int, nargs="+", default=[1, 8])
    p.add_argument("--grids", type=int, nargs="+", default=list(GRIDS))
    p.add_argument("--no-torch", action="store_true", help="skip PyTorch eager")
    a = p.parse_args(argv)

    torch.set_num_threads(a.threads)
    model = build(a)
    print(describe(model.config))
    tmp = None
    folder = Path(a.model) if a.model else None
    if folder is None:
        tmp = tempfile.TemporaryDirectory()
        folder = Path(tmp.name)
        t = time.time()
        export_graphs(model, folder, dynamo=False)
        (folder / SMALL).mkdir()
        quantize_int8(folder, folder / SMALL, model, fallback_images(16), keep_last=True)
        print(f"(exported fp32 + int8 QDQ to a temporary folder in {time.time() - t:.0f} s)")

    backends: dict[str, object] = {}
    if not a.no_torch:
        backends["torch eager"] = None
    backends["ort fp32"] = OnnxHairNet(folder, a.threads)
    if (folder / SMALL / ENCODER.file).exists():
        backends["ort int8"] = OnnxHairNet(folder / SMALL, a.threads)
    c = model.config.feature_channels
    rows: list[tuple[str, int, dict[str, float]]] = []

    def features_fn(name, x):
        if name == "torch eager":
            t = torch.from_numpy(x)
            return lambda: model.decoder(model.encoder(t))
        return lambda: backends[name].features(x)

    def strands_fn(name, f):
        if name == "torch eager":
            t = torch.from_numpy(f)
            return lambda: model.strand_decoder(t)
        sd = backends[name].strand_decoder
        return lambda: sd.run(None, {"features": f})

    rng = np.random.default_rng(0)
    with torch.no_grad():
        for n in a.batches:
            x = fallback_images(n)
            cells = {b: median_ms(features_fn(b, x), a.repeats, a.budget) for b in backends}
            rows.append(("image → features", n, cells))
            print(rows[-1], file=sys.stderr)
        for g in a.grids:
            for n in a.batches:
                f = rng.random((n, c, g, g), dtype=np.float32)
                cells = {b: median_ms(strands_fn(b, f), a.repeats, a.budget) for b in backends}
                rows.append((f"strand decoder {g}² ({g * g / 1e3:.0f}K)", n, cells))
                print(rows[-1], file=sys.stderr)
                del f

    names = list(backends)
    print(f"\n{a.threads} threads, median ms per call (batch N images)\n")
    print("| stage | N | " + " | ".join(names) + " |")
    print("|---|---|" + "---|" * len(names))
    for stage, n, cells in rows:
        print(f"| {stage} | {n} | " + " | ".join(f"{cells[b]:.1f}" for b in names) + " |")
    first = [cells for stage, n, cells in rows if n == 1 and stage == "image → features"]
    if not first:
        return
    per_image = first[0]
    print("\nbatch 1, whole image → strands (features + strand decoder):")
    for stage, n, cells in rows:
        if n == 1 and stage.startswith("strand"):
            total = " | ".join(f"{b} {per_image[b] + cells[b]:.1f} ms" for b in names)
            print(f"  {stage}: {total}")
    if tmp is not None:
        tmp.cleanup()


if __name__ == "__main__":
    sys.exit(main())
