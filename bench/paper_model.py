"""A paper-sized HairNet model folder with random weights, for benchmarks before (or
beside) the trained model: same graphs, same shapes, same cost (17.9 M parameters).

    python -m bench.paper_model /tmp/hairnet-paper [--int8]

Uses the training package's network and exporter (needs torch, the `[train]` extra). The
strands it predicts are noise; timings are what the trained model will cost.
"""

from __future__ import annotations

import argparse
import json
import tempfile
from dataclasses import asdict
from pathlib import Path


def build(out: Path, int8: bool = True, seed: int = 0) -> Path:
    import torch

    from hairnet.model_folder import META, SMALL, hash_table
    from training import export as ex
    from training.model import HairNet, ModelConfig

    torch.manual_seed(seed)
    model = HairNet(ModelConfig()).eval()
    with tempfile.TemporaryDirectory() as tmp:
        ckpt = Path(tmp) / "random.pt"
        torch.save({"model_args": asdict(model.config), "model": model.state_dict()}, ckpt)
        ex.export(ckpt, out, name="hairnet-paper-random", version="random-0", dynamo=False)
    if int8:  # static QDQ on image-like fakes (the exporter does fp16 without calibration)
        ex.quantize_int8(out, out / SMALL, model, ex.fallback_images(16, seed), True)
        meta = json.loads((out / META).read_text())
        meta["files"] = hash_table(out)
        meta["small_variant"] = {"kind": "int8-qdq+fp32-output-convs (random calibration)"}
        (out / META).write_text(json.dumps(meta, indent=2) + "\n")
    return out


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("out", type=Path)
    p.add_argument("--no-int8", action="store_true")
    a = p.parse_args()
    print(build(a.out, int8=not a.no_int8))
