"""Train the view head of a model folder on its frozen encoder (`service.inference.view_head`).

    python -m training.view_head models/hairnet-v1 data/train-v4-s10

1. **Features.** The folder's own encoder (onnxruntime, as the service runs it) encodes
   the views of up to `--samples` training samples of the shard folder's "train" split,
   each read the way an uploaded orientation PNG is (`orientation.from_bgr8`); beside
   each code, the label's body and hair shares on a 16×16 grid.
2. **Fit.** An MLP (two hidden layers of `--hidden`, SiLU) regresses the six view
   parameters, standardised, with a smooth L1 loss (a few far-off samples, a head seen
   from behind taken for one from the front, should not dominate), AdamW and one cycle.
3. **Measured** on the set's "val" split (hairstyles neither the head nor the chunks
   trained on that set have seen), beside the label search it replaces
   (`reconstruct.view.estimate_view`): mean and median absolute error per parameter.
4. **Written** into the folder: `view_head.npz`, its hash in `model.json`'s `files`,
   and `model.json`'s `view_head` block (data, samples, seconds, errors), which the
   model card reads.

The head is only valid for the encoder it was trained on: `make export` runs this after
every export (a changed encoder.onnx would otherwise be read by a stale head).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from hairnet import model_folder as contract
from hairnet import orientation
from hairnet.camera import VIEW_NAMES

BATCH = 16  # encoder batch


def _samples(data_dir: str, split: str, limit: int) -> tuple[list, np.ndarray]:
    """Up to `limit` (shard, hairstyle, view) of a split, in shard order, and their views."""
    from .data import shard_paths, split_of

    picks, views = [], []
    for path in shard_paths(data_dir):
        with np.load(path) as f:  # each f[key] decompresses its array again: read once
            seeds, shard_views = f["seeds"], f["views"]
        val = split_of(seeds, 0.05)  # the training loop's own split
        keep = val if split == "val" else ~val
        for h in np.flatnonzero(keep):
            for v in range(shard_views.shape[1]):
                picks.append((path, int(h), v))
                views.append(shard_views[h, v])
        if len(picks) >= limit:
            break
    return picks[:limit], np.asarray(views[:limit], np.float64)


def encode(
    model, picks: list, progress: str | None = None, labels: bool = False
) -> tuple[np.ndarray, np.ndarray | None]:
    """(N, F) float32 head features of `picks`, read shard by shard (z from `model`'s
    encoder beside the label's shares), and with `labels` their (N, 256, 256) labels."""
    from tqdm import tqdm

    from service.inference.view_head import features

    feats, kept = [], []
    by_shard: dict[Path, list] = {}
    for path, h, v in picks:
        by_shard.setdefault(path, []).append((h, v))
    bar = tqdm(total=len(picks), desc=progress, disable=progress is None, dynamic_ncols=True)
    for path, hv in by_shard.items():
        with np.load(path) as f:
            raw = f["images"]
            inputs = np.stack([orientation.from_bgr8(raw[h, v].transpose(1, 2, 0)) for h, v in hv])
        for s in range(0, len(inputs), BATCH):
            part = inputs[s : s + BATCH]
            z = model.encode(np.ascontiguousarray(part, np.float32))
            feats += [features(zi, x) for zi, x in zip(z, part, strict=True)]
            bar.update(len(part))
        if labels:  # copies: a slice would keep every shard's whole inputs alive
            kept += [x[2].copy() for x in inputs]
    bar.close()
    return np.asarray(feats, np.float32), np.asarray(kept) if labels else None


def fit(x: np.ndarray, y: np.ndarray, hidden: int, epochs: int, seed: int = 0):
    """An MLP x (N, F) → y (N, 6) (`ViewHead`), trained as the module says."""
    import torch

    from service.inference.view_head import ViewHead

    torch.manual_seed(seed)
    mean, scale = y.mean(0), y.std(0) + 1e-9
    X = torch.tensor(x)
    T = torch.tensor(((y - mean) / scale).astype(np.float32))
    net = torch.nn.Sequential(
        torch.nn.Linear(x.shape[1], hidden), torch.nn.SiLU(),
        torch.nn.Linear(hidden, hidden), torch.nn.SiLU(),
        torch.nn.Linear(hidden, y.shape[1]),
    )  # fmt: skip
    batch = 128
    steps = epochs * max(1, len(X) // batch)
    opt = torch.optim.AdamW(net.parameters(), 1e-3, weight_decay=1e-2)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, 2e-3, total_steps=steps)
    for _ in range(epochs):
        perm = torch.randperm(len(X))
        for s in range(0, len(X) - batch + 1, batch):
            idx = perm[s : s + batch]
            loss = torch.nn.functional.smooth_l1_loss(net(X[idx]), T[idx], beta=0.5)
            opt.zero_grad()
            loss.backward()
            opt.step()
            sched.step()
    layers = [m for m in net if isinstance(m, torch.nn.Linear)]
    return ViewHead(
        tuple(m.weight.detach().numpy().T.copy() for m in layers),
        tuple(m.bias.detach().numpy().copy() for m in layers),
        mean,
        scale,
    )


def errors(found: np.ndarray, truth: np.ndarray) -> dict[str, dict[str, float]]:
    """Per view parameter: mean and median absolute error (degrees, metres)."""
    e = np.abs(np.asarray(found) - truth)
    return {
        n: {"mean": round(float(e[:, i].mean()), 4), "median": round(float(np.median(e[:, i])), 4)}
        for i, n in enumerate(VIEW_NAMES)
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m training.view_head",
        description="Train a model folder's view head on its frozen encoder and write it "
        "into the folder (view_head.npz, model.json). Run it after every export.",
    )
    p.add_argument("model", help="model folder (e.g. models/hairnet-v1)")
    p.add_argument("data", help="training shard folder (e.g. data/train-v4-s10)")
    p.add_argument("--samples", type=int, default=28800, help="training samples (default 28800)")
    p.add_argument("--val-samples", type=int, default=800, help="validation samples (800)")
    p.add_argument("--hidden", type=int, default=512, help="hidden units a layer (512)")
    p.add_argument("--epochs", type=int, default=60, help="passes over the samples (60)")
    args = p.parse_args(argv)

    from service.inference.model import HairNetModel
    from service.inference.view_head import ViewHead
    from service.reconstruct.view import estimate_view

    t0 = time.time()
    model = HairNetModel.load(args.model, intra_op_threads=2)
    picks, y = _samples(args.data, "train", args.samples)
    val_picks, val_y = _samples(args.data, "val", args.val_samples)
    x, _ = encode(model, picks, "encode train")
    val_x, val_labels = encode(model, val_picks, "encode val", labels=True)
    t_fit = time.time()
    head = fit(x, y, args.hidden, args.epochs)
    print(f"fit {len(x)} samples, {args.epochs} epochs: {time.time() - t_fit:.0f} s")
    found = head.predict(val_x)
    image = np.zeros(contract.IMAGE_SHAPE, np.float32)
    searched = []
    for label in val_labels:  # the fallback, on the same samples
        image[2] = label
        searched.append(estimate_view(image, model.bust).as_array())
    report = {
        "data": str(args.data),
        "samples": len(x),
        "val_samples": len(val_x),
        "hidden": args.hidden,
        "epochs": args.epochs,
        "seconds": round(time.time() - t0),
        "val_errors": errors(found, val_y),
        "label_search_val_errors": errors(np.asarray(searched), val_y),
    }
    folder = Path(args.model)
    head.save(folder / contract.VIEW_HEAD)
    meta_path = folder / contract.META
    meta = json.loads(meta_path.read_text())
    meta["files"][contract.VIEW_HEAD] = contract.sha256(folder / contract.VIEW_HEAD)
    meta["view_head"] = report
    meta_path.write_text(json.dumps(meta, indent=2) + "\n")
    assert ViewHead.load(folder / contract.VIEW_HEAD).weights[0].shape == head.weights[0].shape
    for name, e in report["val_errors"].items():
        s = report["label_search_val_errors"][name]
        print(f"  {name}: head {e['mean']:.3f} (median {e['median']:.3f}), "
              f"label search {s['mean']:.3f} (median {s['median']:.3f})")  # fmt: skip
    print(f"wrote {folder / contract.VIEW_HEAD} and {meta_path} in {report['seconds']} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
